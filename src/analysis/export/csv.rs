//! One state as plain CSV: the header `id,x,y,vx,vy`, then a row per disk, positions
//! wrapped into [0, L); every number in the shortest form that reads back to the same
//! f64. Nothing else in the file (`pandas.read_csv` reads it without options); what
//! the state is (its time, collisions, box) goes beside it as JSON ([`metadata`]).

use std::io::Write;

use crate::config::Config;
use crate::log::Snapshot;
use crate::physics::theory::box_length;

/// Writes the table.
pub fn write_state(w: &mut impl Write, snap: &Snapshot) -> std::io::Result<()> {
    writeln!(w, "id,x,y,vx,vy")?;
    for k in 0..snap.len() {
        writeln!(
            w,
            "{k},{:?},{:?},{:?},{:?}",
            snap.x[k], snap.y[k], snap.vx[k], snap.vy[k]
        )?;
    }
    Ok(())
}

/// What the table is: the log, the state's time, collisions, collisions per particle
/// 2C/N and snapshot index (when it is a snapshot); the run's N, area fraction η, T₀,
/// seed and restitution law (as in the log's config); the box side L, σ, m and the
/// temperature T = m Σ v² / (2N), as one JSON object.
pub fn metadata(log: &str, config: &Config, snap: &Snapshot, snapshot: bool) -> serde_json::Value {
    let n = snap.len();
    serde_json::json!({
        "log": log,
        "t": snap.time,
        "collisions": snap.collisions,
        "collisions_per_particle": 2.0 * snap.collisions as f64 / n as f64,
        "snapshot": if snapshot { Some(snap.index) } else { None },
        "n": n,
        "eta": config.eta,
        "t0": config.t0,
        "seed": config.seed,
        "restitution": config.restitution,
        "box_length": box_length(config.n, config.eta, config.sigma),
        "sigma": config.sigma,
        "mass": config.mass,
        "temperature": snap.temperature(config.mass),
        "columns": {"id": "disk id", "x": "x at t, wrapped into [0, L) [sigma]",
                    "y": "y at t, wrapped into [0, L) [sigma]",
                    "vx": "velocity x [sqrt(T0/m)]", "vy": "velocity y [sqrt(T0/m)]"},
    })
}
