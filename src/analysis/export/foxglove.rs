//! A companion MCAP file for Foxglove: the disks of every snapshot drawn to scale in the
//! box (`/disks`, `foxglove.SceneUpdate`: one flat cylinder per disk, coloured by its
//! speed |v|/v_T on the same scale as `granlog render`, and the box outline), the energy
//! samples and the collision statistics as plottable JSON (`/energy`: T, kinetic energy,
//! 2C/N, dissipated, the theory's T where it has one; `/collisions`: collision
//! frequency against Enskog's, inelastic fraction, P/(nT) per time bin), and what a
//! reader should know as `foxglove.Log` (`/log`: the run, its end, the statistics'
//! warnings).
//!
//! Time: 1 unit of simulated time = 1 s of the file's `log_time` (nanoseconds,
//! saturating past t = 1.8·10¹⁰; the exact time is inside every message as `t`). The
//! state is the log's: nothing is computed here that `granlog stats` does not compute.

use std::collections::BTreeMap;
use std::io::{Seek, Write};
use std::path::Path;

use serde_json::{json, Value};

use super::{for_each_frame, Frames};
use crate::analysis::stats::{log_stats, StatsOptions};
use crate::config::Config;
use crate::error::{Error, Result};
use crate::log::Snapshot;
use crate::physics::theory::box_length;

/// The channels: topic, schema name, schema text.
const CHANNELS: [(&str, &str, &str); 4] = [
    ("/disks", "foxglove.SceneUpdate", SCENE_SCHEMA),
    ("/energy", "granlog.export.Energy", ENERGY_SCHEMA),
    ("/collisions", "granlog.export.CollisionBin", BIN_SCHEMA),
    ("/log", "foxglove.Log", LOG_SCHEMA),
];

const SCENE_SCHEMA: &str = r#"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"foxglove.SceneUpdate","description":"Foxglove's SceneUpdate (https://docs.foxglove.dev/docs/visualization/message-schemas/scene-update): one entity per snapshot, the disks as flat cylinders in frame 'box' (units of sigma), the box outline as a line loop; the entity's metadata holds t, collisions and the snapshot index","type":"object","properties":{"deletions":{"type":"array"},"entities":{"type":"array","items":{"type":"object","required":["timestamp","frame_id","id","lifetime","frame_locked","metadata","arrows","cubes","spheres","cylinders","lines","triangles","texts","models"]}}},"required":["deletions","entities"]}"#;
const ENERGY_SCHEMA: &str = r#"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"granlog.export.Energy","description":"One energy sample of the log, for plotting","type":"object","properties":{"t":{"type":"number","description":"simulated time [sigma*sqrt(m/T0)]"},"T":{"type":"number","description":"temperature [T0]"},"kinetic_energy":{"type":"number"},"cpp":{"type":"number","description":"2C/N"},"dissipated":{"type":"number"},"haff":{"type":["number","null"],"description":"Haff's law T(t) for a constant-eps gas"},"ode":{"type":["number","null"],"description":"the step law's cooling ODE"}},"required":["t","T","kinetic_energy","cpp","dissipated"],"additionalProperties":false}"#;
const BIN_SCHEMA: &str = r#"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"granlog.export.CollisionBin","description":"One time bin of granlog stats' collision table, at its end time","type":"object","properties":{"t_start":{"type":"number"},"t_end":{"type":"number"},"collisions":{"type":"integer"},"frequency":{"type":"number","description":"collisions per particle per unit time"},"enskog":{"type":"number","description":"Enskog's frequency at the bin's temperature"},"frequency_over_enskog":{"type":"number"},"inelastic_fraction":{"type":"number"},"pressure_ratio":{"type":"number","description":"P/(nT) from the collisional virial"}},"required":["t_start","t_end","collisions","frequency","enskog","frequency_over_enskog","inelastic_fraction","pressure_ratio"],"additionalProperties":false}"#;
const LOG_SCHEMA: &str = r#"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"foxglove.Log","description":"Foxglove's Log (https://docs.foxglove.dev/docs/visualization/message-schemas/log); t is the exact simulated time","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}},"level":{"type":"integer","minimum":0,"maximum":5},"message":{"type":"string"},"name":{"type":"string"},"file":{"type":"string"},"line":{"type":"integer","minimum":0},"t":{"type":"number"}},"required":["timestamp","level","message","name","file","line"]}"#;

/// Foxglove log levels.
const INFO: u8 = 2;
const WARNING: u8 = 3;

/// Simulated time as the companion's log time: 1 unit = 1 s, in ns, saturating.
pub fn log_time(t: f64) -> u64 {
    (t * 1e9).round().clamp(0.0, u64::MAX as f64) as u64
}

/// Foxglove's time type for simulated time t (1 unit = 1 s), saturating.
fn stamp(t: f64) -> Value {
    let ns = log_time(t);
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

fn pose(x: f64, y: f64) -> Value {
    json!({"position": {"x": x, "y": y, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}})
}

/// The colour of speed s = |v|/v_T: blue (0) through green to red (3 and more).
fn colour(s: f64) -> Value {
    let u = (s / 3.0).clamp(0.0, 1.0);
    let (r, g, b) = if u < 0.5 {
        (0.0, 2.0 * u, 1.0 - 2.0 * u)
    } else {
        (2.0 * u - 1.0, 2.0 - 2.0 * u, 0.0)
    };
    json!({"r": r, "g": g, "b": b, "a": 1.0})
}

/// The scene of one snapshot: its disks and the box.
fn scene(config: &Config, snap: &Snapshot) -> Value {
    let l = box_length(config.n, config.eta, config.sigma);
    let s = config.sigma;
    let n = snap.len().max(1) as f64;
    let v2: f64 = snap
        .vx
        .iter()
        .zip(&snap.vy)
        .map(|(a, b)| a * a + b * b)
        .sum();
    let v_t = (v2 / n).sqrt().max(f64::MIN_POSITIVE);
    let disks: Vec<Value> = (0..snap.len())
        .map(|k| {
            let speed = (snap.vx[k] * snap.vx[k] + snap.vy[k] * snap.vy[k]).sqrt() / v_t;
            json!({"pose": pose(snap.x[k], snap.y[k]), "size": {"x": s, "y": s, "z": 0.05 * s},
                   "bottom_scale": 1.0, "top_scale": 1.0, "color": colour(speed)})
        })
        .collect();
    let corner = |x: f64, y: f64| json!({"x": x, "y": y, "z": 0.0});
    let outline = json!({
        "type": 1, "pose": pose(0.0, 0.0), "thickness": 0.1 * s, "scale_invariant": false,
        "points": [corner(0.0, 0.0), corner(l, 0.0), corner(l, l), corner(0.0, l)],
        "color": {"r": 0.5, "g": 0.5, "b": 0.5, "a": 1.0}, "colors": [], "indices": [],
    });
    let meta = |k: &str, v: String| json!({"key": k, "value": v});
    json!({
        "deletions": [],
        "entities": [{
            "timestamp": stamp(snap.time), "frame_id": "box", "id": "disks",
            "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": false,
            "metadata": [meta("t", format!("{:?}", snap.time)),
                         meta("collisions", snap.collisions.to_string()),
                         meta("snapshot", snap.index.to_string())],
            "arrows": [], "cubes": [], "spheres": [], "cylinders": disks, "lines": [outline],
            "triangles": [], "texts": [], "models": [],
        }],
    })
}

fn log_message(t: f64, level: u8, message: String) -> Value {
    json!({"timestamp": stamp(t), "level": level, "message": message, "name": "granlog",
           "file": "", "line": 0, "t": t})
}

/// What was written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Written {
    pub scenes: u64,
    pub samples: u64,
    pub bins: u64,
    pub logs: u64,
}

/// Writes the companion of the log at `path` into `out`: the scenes of `frames`, every
/// energy sample and collision bin, and the log messages; returns the counts.
pub fn write_companion<W: Write + Seek>(path: &Path, frames: &Frames, out: W) -> Result<Written> {
    let stats = log_stats(path, &StatsOptions::default(), |_| {})?;
    let io = |e: mcap::McapError| Error::bad_log(path, format!("writing the companion: {e}"));
    let mut w = mcap::WriteOptions::new()
        .profile("granlog-foxglove")
        .library(crate::log::format::LIBRARY)
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .create(out)
        .map_err(io)?;
    let mut ids = BTreeMap::new();
    for (topic, name, text) in CHANNELS {
        let schema = w
            .add_schema(name, "jsonschema", text.as_bytes())
            .map_err(io)?;
        let id = w
            .add_channel(schema, topic, "json", &BTreeMap::new())
            .map_err(io)?;
        ids.insert(topic, id);
    }
    // Messages in time order over all channels: collected, then sorted (stably) by time.
    let mut messages: Vec<(f64, &str, Value)> = Vec::new();
    let mut scenes = 0;
    for_each_frame(path, frames, |config, snap| {
        messages.push((snap.time, "/disks", scene(config, snap)));
        scenes += 1;
        Ok(())
    })?;
    for p in &stats.temperature {
        messages.push((
            p.t,
            "/energy",
            json!({"t": p.t, "T": p.temperature,
            "kinetic_energy": p.kinetic_energy, "cpp": p.cpp,
            "dissipated": p.dissipated,
            "haff": p.haff, "ode": p.ode}),
        ));
    }
    for b in &stats.collisions {
        messages.push((
            b.t_end,
            "/collisions",
            json!({"t_start": b.t_start, "t_end": b.t_end,
            "collisions": b.collisions, "frequency": b.frequency, "enskog": b.enskog,
            "frequency_over_enskog": b.frequency / b.enskog,
            "inelastic_fraction": b.inelastic_fraction, "pressure_ratio": b.pressure_ratio}),
        ));
    }
    let c = &stats.config;
    messages.push((
        0.0,
        "/log",
        log_message(
            0.0,
            INFO,
            format!(
                "granlog log {}: N = {}, eta = {}, seed {}, {} collision records{}",
                path.display(),
                c.n,
                c.eta,
                c.seed,
                stats.records,
                if stats.complete {
                    ""
                } else {
                    " (the log is not complete)"
                }
            ),
        ),
    ));
    if !stats.complete {
        let t_last = stats.temperature.last().map_or(0.0, |p| p.t);
        messages.push((
            t_last,
            "/log",
            log_message(
                t_last,
                WARNING,
                format!(
                    "the log is not complete: it ends at t = {t_last} (granlog info {} says why)",
                    path.display()
                ),
            ),
        ));
    }
    messages.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut written = Written {
        scenes,
        samples: 0,
        bins: 0,
        logs: 0,
    };
    for (sequence, (t, topic, value)) in messages.into_iter().enumerate() {
        match topic {
            "/energy" => written.samples += 1,
            "/collisions" => written.bins += 1,
            "/log" => written.logs += 1,
            _ => {}
        }
        let header = mcap::records::MessageHeader {
            channel_id: ids[topic],
            sequence: sequence as u32,
            log_time: log_time(t),
            publish_time: log_time(t),
        };
        let data = serde_json::to_vec(&value).expect("JSON values serialise");
        w.write_to_known_channel(&header, &data).map_err(io)?;
    }
    w.finish().map_err(io)?;
    Ok(written)
}
