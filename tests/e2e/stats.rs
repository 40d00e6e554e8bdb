//! Statistics from the log alone, against theory and against the engine.

use std::process::Command;

use crate::common::{record, small, temp_dir};
use granlog::analysis::stats::{log_stats, StatsOptions};
use granlog::physics::restitution::Law;

#[test]
fn elastic_gas_matches_enskog_rate_pressure_and_impact_speeds() {
    let dir = temp_dir("stats-elastic");
    let path = dir.join("elastic.mcap");
    let mut config = small(2000, 0.1, Law::Elastic, 200.0, 50);
    config.record.log_t_min = 1.0;
    record(&path, &config);
    let s = log_stats(&path, &StatsOptions::default(), |_| {}).unwrap();
    assert!(s.complete);
    // Time-weighted over the bins after t = 10 (equilibrated).
    let late: Vec<_> = s.collisions.iter().filter(|b| b.t_start >= 10.0).collect();
    let span: f64 = late.iter().map(|b| b.t_end - b.t_start).sum();
    let avg = |f: &dyn Fn(&granlog::analysis::stats::CollisionBin) -> f64| {
        late.iter()
            .map(|b| f(b) * (b.t_end - b.t_start))
            .sum::<f64>()
            / span
    };
    let rate = avg(&|b| b.frequency / b.enskog);
    let pressure = avg(&|b| b.pressure_ratio);
    eprintln!(
        "frequency/Enskog {rate:.4}, P/(nT) {pressure:.4} vs {:.4}",
        s.eos_elastic
    );
    assert!(
        (rate - 1.0).abs() < 0.03,
        "collision frequency / Enskog = {rate}"
    );
    assert!(
        (pressure / s.eos_elastic - 1.0).abs() < 0.03,
        "P/(nT) = {pressure}"
    );
    let imp = s.impact_speeds.as_ref().unwrap();
    let du = imp.u[1] - imp.u[0];
    let mean: f64 = imp
        .u
        .iter()
        .zip(&imp.density)
        .map(|(u, d)| u * d * du)
        .sum();
    assert!(
        (mean / (std::f64::consts::PI / 2.0).sqrt() - 1.0).abs() < 0.02,
        "mean g/v_T = {mean}"
    );
    for sn in &s.snapshots[1..] {
        let v = &sn.velocity;
        assert!(
            v.a2.abs() < 4.0 * v.a2_error,
            "elastic a2 = {} ± {}",
            v.a2,
            v.a2_error
        );
        assert!((v.temperature - 1.0).abs() < 1e-9);
    }
}

#[test]
fn temperature_from_records_and_theory_columns() {
    let dir = temp_dir("stats-step");
    let path = dir.join("step.mcap");
    let produced = record(&path, &small(1000, 0.1, Law::PAPER, 30.0, 51));
    let s = log_stats(&path, &StatsOptions::default(), |_| {}).unwrap();
    assert_eq!(s.records, produced.collisions.len() as u64);
    assert_eq!(s.temperature.len(), produced.samples.len());
    for p in &s.temperature {
        assert!(p.haff.is_some() && p.ode.is_some());
    }
    // T at the end of the last bin, from the records alone, is the final sample's T.
    let last_bin = s.collisions.last().unwrap();
    let last_sample = produced.samples.last().unwrap();
    assert!((last_bin.temperature_end / last_sample.temperature - 1.0).abs() < 1e-9);
    let total: u64 = s.collisions.iter().map(|b| b.collisions).sum();
    assert_eq!(total, s.records);
    assert!(s.impact_speeds.as_ref().unwrap().below_g_star.unwrap() > 0.0);
    // Marks select snapshots.
    let opts = StatsOptions {
        marks_cpp: vec![0.0, 30.0],
        ..StatsOptions::default()
    };
    let s = log_stats(&path, &opts, |_| {}).unwrap();
    let cpps: Vec<f64> = s.snapshots.iter().map(|x| x.cpp).collect();
    assert_eq!(cpps, vec![0.0, 30.0]);
}

/// A run stopped by time early on has two snapshots within half a spacing of 2C/N = 0
/// (its initial one and its end at t = 2): the mark takes the nearest, in stats and in
/// render, where both were taken.
#[test]
fn a_mark_takes_one_snapshot_even_with_two_near_it() {
    let dir = temp_dir("stats-one-mark");
    let path = dir.join("early.mcap");
    let mut config = small(400, 0.1, Law::PAPER, 40.0, 53);
    config.stop = granlog::config::StopConfig {
        until_time: Some(2.0),
        ..Default::default()
    };
    record(&path, &config);
    let all = log_stats(&path, &StatsOptions::default(), |_| {}).unwrap();
    assert_eq!(all.snapshots.len(), 2);
    assert!(all.snapshots[1].cpp > 0.0 && all.snapshots[1].cpp < 5.0);
    let one = |m: f64| {
        let opts = StatsOptions {
            marks_cpp: vec![m],
            ..StatsOptions::default()
        };
        let s = log_stats(&path, &opts, |_| {}).unwrap();
        s.snapshots.iter().map(|x| x.index).collect::<Vec<_>>()
    };
    assert_eq!(one(0.0), vec![Some(0)]);
    assert_eq!(one(4.0), vec![Some(1)]);
    let o = crate::common::granlog(
        &[
            "render",
            "early.mcap",
            "--out",
            "fig",
            "--marks",
            "0",
            "--size",
            "200",
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(0), "{}", crate::common::stderr(&o));
    assert!(dir.join("fig/snapshot_0000.png").exists());
    assert!(!dir.join("fig/snapshot_0001.png").exists());
    // A mark answered from afar (the run stopped before it) is said to be; one at a
    // snapshot is not.
    let o = crate::common::granlog(&["stats", "early.mcap", "--marks", "4"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", crate::common::stderr(&o));
    let note = "granlog: note: no snapshot at a mark: answered by the nearest snapshot: 2C/N = 4 by the one at ";
    assert!(
        crate::common::stderr(&o).contains(note),
        "{}",
        crate::common::stderr(&o)
    );
    let o = crate::common::granlog(&["stats", "early.mcap", "--marks", "0"], &dir);
    assert!(
        !crate::common::stderr(&o).contains("note"),
        "{}",
        crate::common::stderr(&o)
    );
    // Marks are collisions per particle: NaN and negative ones are refused, in one line.
    for (cmd, bad) in [
        ("stats", "-1"),
        ("stats", "nan"),
        ("render", "-1"),
        ("render", "inf"),
    ] {
        let marks = format!("--marks={bad}");
        let mut args = vec![cmd, "early.mcap", marks.as_str()];
        if cmd == "render" {
            args.extend(["--out", "fig2"]);
        }
        let o = crate::common::granlog(&args, &dir);
        let err = crate::common::stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{cmd} {bad}: {err}");
        assert!(
            err.contains("--marks: must be finite numbers >= 0") && err.lines().count() == 1,
            "{cmd} {bad}: {err}"
        );
    }
}

#[test]
fn stats_command_text_json_csv_and_bad_files() {
    let dir = temp_dir("stats-cli");
    let path = dir.join("r.mcap");
    record(
        &path,
        &small(500, 0.1, Law::Constant { eps: 0.9, tc: None }, 20.0, 52),
    );
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_granlog"))
            .args(args)
            .current_dir(&dir)
            .output()
            .unwrap()
    };
    let o = run(&["stats", "r.mcap", "--csv", "tables"]);
    assert_eq!(o.status.code(), Some(0));
    let text = String::from_utf8_lossy(&o.stdout);
    for needle in ["temperature", "Haff", "Enskog", "P/(nT)", "a2"] {
        assert!(text.contains(needle), "{needle} missing from {text}");
    }
    for f in [
        "temperature.csv",
        "collisions.csv",
        "snapshots.csv",
        "velocity_distribution.csv",
        "density_variance.csv",
        "structure_factor.csv",
        "impact_speeds.csv",
    ] {
        let body = std::fs::read_to_string(dir.join("tables").join(f)).unwrap();
        assert!(body.lines().count() > 1, "{f} is empty");
    }
    let o = run(&["stats", "r.mcap", "--json", "--times", "5"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["temperature"].as_array().unwrap().len() > 10);
    // The state rebuilt at t = 5 is analysed beside the recorded snapshots.
    let at5: Vec<_> = v["snapshots"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["index"].is_null())
        .collect();
    assert_eq!(at5.len(), 1);
    assert_eq!(at5[0]["t"], 5.0);
    let (_, state) = granlog::analysis::replay::state_at(&path, 5.0).unwrap();
    let t5: f64 = state
        .vx
        .iter()
        .zip(&state.vy)
        .map(|(a, b)| a * a + b * b)
        .sum::<f64>()
        / (2.0 * 500.0);
    assert!((at5[0]["velocity"]["temperature"].as_f64().unwrap() / t5 - 1.0).abs() < 1e-12);

    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(dir.join("cut.mcap"), &bytes[..bytes.len() * 2 / 3]).unwrap();
    let o = run(&["stats", "cut.mcap"]);
    assert_eq!(o.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&o.stdout).contains("NOT complete"));
    std::fs::write(dir.join("junk.mcap"), b"\x89MCAP0\r\n garbage").unwrap();
    let o = run(&["stats", "junk.mcap"]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(String::from_utf8_lossy(&o.stderr).lines().count(), 1);
}
