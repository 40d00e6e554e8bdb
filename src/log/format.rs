//! The log format (version 3): channel names, embedded schemas, units, and the MCAP
//! writer settings that make files byte-identical. The binary channels' layouts are
//! encoded and decoded in [`super::collisions`] and [`super::snapshot`], on the column
//! conventions of [`super::columns`]. Specified in `docs/format.md` and `schemas/`.

/// Version of the whole log format; bumped with any change to a channel.
pub const FORMAT_VERSION: u32 = 3;

/// MCAP header profile.
pub const PROFILE: &str = "granlog";
/// Fixed MCAP `library` string: the program, never the mcap crate's own version.
pub const LIBRARY: &str = concat!("granlog ", env!("CARGO_PKG_VERSION"));
/// zstd level of the chunks. Level 1, not 3: the writer thread runs beside the event
/// loop, and on this project's machines whatever runs on the other core slows the event
/// loop (a busy loop there: 6-20 % at N = 1e4); level 1 takes 30 % less of the writer's
/// time (N = 1e5 to 50 cpp: 0.24 s of CPU against 0.33) for 1 % more bytes (20.39
/// against 20.17 per collision).
pub const ZSTD_LEVEL: u32 = 1;
/// Collisions per `/collisions` message.
pub const BATCH_SIZE: usize = 4096;
/// A chunk is closed after this many `/collisions` messages (and after every snapshot).
pub const CHUNK_BATCHES: usize = 8;
/// … or after this many `/energy` messages.
pub const CHUNK_OTHERS: usize = 4096;

/// Topic of the run metadata channel.
pub const TOPIC_RUN: &str = "/run";
/// Topic of the collision records.
pub const TOPIC_COLLISIONS: &str = "/collisions";
/// Topic of the energy samples.
pub const TOPIC_ENERGY: &str = "/energy";
/// Topic of the snapshots.
pub const TOPIC_SNAPSHOTS: &str = "/snapshots";
/// Name of the MCAP Metadata record.
pub const METADATA_NAME: &str = "granlog";

/// Message and schema encoding of the binary column channels.
pub const COLUMNS_ENCODING: &str = "granlog.columns";

/// Schema name and text of `/run`.
pub const RUN_SCHEMA: (&str, &str) = (
    "granlog.Run.v1",
    include_str!("../../schemas/granlog.Run.v1.schema.json"),
);
/// Schema name and text of `/energy`.
pub const ENERGY_SCHEMA: (&str, &str) = (
    "granlog.EnergySample.v1",
    include_str!("../../schemas/granlog.EnergySample.v1.schema.json"),
);
/// Schema name and text of `/collisions`.
pub const COLLISION_SCHEMA: (&str, &str) = (
    "granlog.CollisionBatch.v2",
    include_str!("../../schemas/granlog.CollisionBatch.v2.json"),
);
/// Schema name and text of `/snapshots`.
pub const SNAPSHOT_SCHEMA: (&str, &str) = (
    "granlog.Snapshot.v3",
    include_str!("../../schemas/granlog.Snapshot.v3.json"),
);
/// Units of the recorded quantities.
pub const UNITS: [(&str, &str); 5] = [
    ("length", "sigma (disk diameter)"),
    ("mass", "m (disk mass)"),
    (
        "temperature",
        "T0 scale: T = sum m v^2 / (2N), energy in the same unit",
    ),
    (
        "time",
        "sigma * sqrt(m / T0); log_time = simulated time in ns",
    ),
    ("velocity", "sqrt(T0 / m)"),
];

/// Simulated time to MCAP log time (nanoseconds, saturating).
pub fn log_time(t: f64) -> u64 {
    (t * 1e9).round().clamp(0.0, u64::MAX as f64) as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_schemas_are_json() {
        for (_, text) in [RUN_SCHEMA, ENERGY_SCHEMA, COLLISION_SCHEMA, SNAPSHOT_SCHEMA] {
            serde_json::from_str::<serde_json::Value>(text).unwrap();
        }
    }
}
