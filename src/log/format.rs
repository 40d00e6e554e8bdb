//! The log format (version 4): channel names, embedded schemas, units, and the MCAP
//! writer settings that make files byte-identical. The binary channels' layouts are
//! encoded and decoded in [`super::collisions`] and [`super::snapshot`], on the column
//! conventions of [`super::columns`]. Specified in `docs/format.md` and `schemas/`.

use std::collections::BTreeMap;

/// Version of the whole log format; bumped with any change to a channel.
pub const FORMAT_VERSION: u32 = 4;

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
/// Topic of what the run said (its warnings), format 4 on.
pub const TOPIC_LOG: &str = "/log";
/// Name of the MCAP Metadata record.
pub const METADATA_NAME: &str = "granlog";

/// Message and schema encoding of the binary column channels.
pub const COLUMNS_ENCODING: &str = "granlog.columns";

/// Schema name and text of `/run`.
pub const RUN_SCHEMA: (&str, &str) = (
    "granlog.Run.v2",
    include_str!("../../schemas/granlog.Run.v2.schema.json"),
);
/// Schema name and text of `/log` (Foxglove's name, so that its Log panel shows them).
pub const LOG_SCHEMA: (&str, &str) = (
    "foxglove.Log",
    include_str!("../../schemas/granlog.Log.v1.schema.json"),
);
/// Schema name and text of `/energy`.
pub const ENERGY_SCHEMA: (&str, &str) = (
    "granlog.EnergySample.v1",
    include_str!("../../schemas/granlog.EnergySample.v1.schema.json"),
);
/// Schema name and text of `/collisions`.
pub const COLLISION_SCHEMA: (&str, &str) = (
    "granlog.CollisionBatch.v3",
    include_str!("../../schemas/granlog.CollisionBatch.v3.json"),
);
/// Schema name and text of `/snapshots`.
pub const SNAPSHOT_SCHEMA: (&str, &str) = (
    "granlog.Snapshot.v3",
    include_str!("../../schemas/granlog.Snapshot.v3.json"),
);
/// Units of the recorded quantities (format 4 on).
pub const UNITS: [(&str, &str); 6] = [
    ("length", "sigma (disk diameter)"),
    (
        "log_time",
        "the IEEE-754 binary64 bit pattern of the simulated time t, as an unsigned integer \
         (order-preserving for t >= 0; t = f64::from_bits(log_time))",
    ),
    ("mass", "m (disk mass)"),
    (
        "temperature",
        "T0 scale: T = sum m v^2 / (2N), energy in the same unit",
    ),
    ("time", "sigma * sqrt(m / T0)"),
    ("velocity", "sqrt(T0 / m)"),
];

/// Units of formats 2 and 3, whose log time was the simulated time in nanoseconds.
pub const UNITS_V3: [(&str, &str); 5] = [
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

/// The units a start message of format `format` carries (none before format 2).
pub fn units(format: u64) -> Option<BTreeMap<&'static str, &'static str>> {
    match format {
        0 | 1 => None,
        2 | 3 => Some(UNITS_V3.into_iter().collect()),
        _ => Some(UNITS.into_iter().collect()),
    }
}

/// Simulated time to MCAP log time, format 4 on: the bit pattern of t. For t ≥ 0 the
/// map is strictly increasing and exact over every time a run can reach (nanoseconds
/// saturated at 2⁶⁴ ns ≈ 1.8·10¹⁰ time units), so `log_time` orders the messages and
/// indexes them by time; `t = f64::from_bits(log_time)` gives the time back. Negative
/// times, −0.0 and NaN (which a run never has) map to 0.
pub fn log_time(t: f64) -> u64 {
    if t > 0.0 {
        t.to_bits()
    } else {
        0
    }
}

/// The simulated time of an MCAP log time in a log of format `format` (1 to 3: ns).
pub fn time_of_log_time(log_time: u64, format: u64) -> f64 {
    if format >= 4 {
        f64::from_bits(log_time)
    } else {
        log_time as f64 * 1e-9
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_schemas_are_json() {
        for (_, text) in [
            RUN_SCHEMA,
            ENERGY_SCHEMA,
            COLLISION_SCHEMA,
            SNAPSHOT_SCHEMA,
            LOG_SCHEMA,
        ] {
            serde_json::from_str::<serde_json::Value>(text).unwrap();
        }
    }
}
