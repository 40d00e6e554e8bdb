//! The pictures of a sweep: T(t) of every point with its band of ± one standard error
//! over the replicas, on one plot (`temperature.png`, `.svg`); and a2 and the largest
//! cluster at each snapshot mark against the first varied parameter
//! (`parameter.png`, `.svg`; one series per mark and per value of the other varied
//! keys). Drawn by `crate::analysis::render`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::analysis::render::{
    format_number, write_ensemble_parameter, write_ensemble_temperature, BandSeries, ParameterPanel,
};
use crate::error::Result;

use super::ensemble::{Ensemble, Estimate};

/// A point's parameters as a legend label: `eps_star = 0.6, eta = 0.1`.
fn label(keys: &[String], params: &BTreeMap<String, Value>, skip: Option<&str>) -> String {
    let short = |k: &str| k.rsplit('.').next().unwrap_or(k).to_string();
    let parts: Vec<String> = keys
        .iter()
        .filter(|k| Some(k.as_str()) != skip)
        .filter_map(|k| {
            params
                .get(k)
                .map(|v| format!("{} = {}", short(k), plain(v)))
        })
        .collect();
    parts.join(", ")
}

/// A value for a legend: strings without quotes; an object as its `law` (if any) and
/// its other fields `k=v` (`constant eps=0.8`).
fn plain(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        Value::Object(map) => {
            let mut parts: Vec<String> = map.get("law").map(plain).into_iter().collect();
            parts.extend(
                map.iter()
                    .filter(|(k, _)| k.as_str() != "law")
                    .map(|(k, v)| format!("{k}={}", plain(v))),
            );
            parts.join(" ")
        }
        v => v.to_string(),
    }
}

fn point3(x: f64, e: &Estimate) -> (f64, f64, Option<f64>) {
    (x, e.mean, e.se)
}

/// Draws the sweep's pictures into `dir`; returns the files and what was not drawn.
pub fn render_ensemble(
    e: &Ensemble,
    dir: &Path,
    title: &str,
) -> Result<(Vec<PathBuf>, Vec<String>)> {
    let mut files = Vec::new();
    let mut notes = Vec::new();
    let series: Vec<BandSeries> = e
        .points
        .iter()
        .filter(|p| p.complete > 0)
        .map(|p| BandSeries {
            label: format!(
                "{} ({} of {} replicas)",
                if e.keys.is_empty() {
                    "all runs".into()
                } else {
                    label(&e.keys, &p.params, None)
                },
                p.complete,
                p.replicas
            ),
            points: e
                .temperature
                .iter()
                .filter(|r| r.point == p.point)
                .map(|r| point3(r.t, &r.temperature))
                .collect(),
        })
        .collect();
    if series.is_empty() {
        notes.push("no complete run: nothing to draw".into());
        return Ok((files, notes));
    }
    files.extend(write_ensemble_temperature(
        dir,
        &["Temperature against time: mean over the replicas", title],
        &series,
    )?);
    // Against the first varied key whose values are numbers.
    let Some(x_key) = e.keys.iter().find(|k| {
        e.points
            .iter()
            .all(|p| p.params.get(*k).is_some_and(Value::is_number))
    }) else {
        notes.push("no numeric varied parameter: no plot against it".into());
        return Ok((files, notes));
    };
    let mut a2: BTreeMap<(String, u64), BandSeries> = BTreeMap::new();
    let mut cluster: BTreeMap<(String, u64), BandSeries> = BTreeMap::new();
    for r in &e.snapshots {
        if r.snapshot == 0 || r.replicas == 0 {
            continue; // the initial state: the same for every point
        }
        let p = &e.points[r.point];
        let x = p.params[x_key].as_f64().expect("a number");
        let others = label(&e.keys, &p.params, Some(x_key));
        let name = format!(
            "2C/N ≈ {}{}",
            format_number(r.cpp.mean, 3),
            if others.is_empty() {
                String::new()
            } else {
                format!(", {others}")
            }
        );
        for (map, est) in [(&mut a2, &r.a2), (&mut cluster, &r.largest_cluster)] {
            map.entry((others.clone(), r.snapshot))
                .or_insert_with(|| BandSeries {
                    label: name.clone(),
                    points: Vec::new(),
                })
                .points
                .push(point3(x, est));
        }
    }
    let finish = |m: BTreeMap<(String, u64), BandSeries>| {
        m.into_values()
            .map(|mut s| {
                s.points.sort_by(|a, b| a.0.total_cmp(&b.0));
                s
            })
            .collect::<Vec<_>>()
    };
    let panels = [
        ParameterPanel {
            y_desc: "Sonine coefficient a₂".into(),
            series: finish(a2),
        },
        ParameterPanel {
            y_desc: "largest cluster / N".into(),
            series: finish(cluster),
        },
    ];
    if panels[0].series.is_empty() {
        notes.push("no snapshot after the start: no plot against the parameter".into());
        return Ok((files, notes));
    }
    files.extend(write_ensemble_parameter(
        dir,
        "parameter",
        &[
            "Velocity and clustering at the snapshot marks, mean over the replicas",
            title,
        ],
        x_key,
        &panels,
    )?);
    Ok((files, notes))
}
