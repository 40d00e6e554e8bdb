//! `granlog sweep`: a planned sweep run locally gives each run the log the same `granlog
//! run` typed by hand gives, byte for byte; `status` tells complete, running, failed
//! (killed), stale and missing runs from their files; running again does only what is
//! missing; bad points are refused before anything runs; the ensemble statistics are the
//! mean and standard error of the replicas' own numbers; the Slurm script asks for the
//! runs left. (`.ci/run` submits a sweep to a real Slurm: tests/slurm/.)

use std::path::Path;
use std::process::Command;

use granlog::log::{read_log, Flow, Topic};

use crate::common::{granlog, stderr, temp_dir};

const SWEEP: &str = r#"{"base": {"n": 400, "stop": {"until_cpp": 30}, "record": {"snapshot_every_cpp": 10}},
 "vary": {"restitution.eps_star": [0.6, 0.8]},
 "replicas": 3, "seed": 11}"#;

fn ok(o: &std::process::Output, what: &str) -> String {
    assert!(o.status.success(), "{what}: {:?} {}", o.status, stderr(o));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn status_json(dir: &Path) -> serde_json::Value {
    let o = granlog(&["sweep", "status", "d", "--json"], dir);
    serde_json::from_slice(&o.stdout).unwrap()
}

fn states(dir: &Path) -> Vec<String> {
    status_json(dir)["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["state"].as_str().unwrap().to_string())
        .collect()
}

fn modified(p: &Path) -> std::time::SystemTime {
    std::fs::metadata(p).unwrap().modified().unwrap()
}

#[test]
fn a_sweep_runs_as_runs_by_hand_and_says_where_each_run_is() {
    let dir = temp_dir("sweep");
    std::fs::write(dir.join("sweep.json"), SWEEP).unwrap();
    let said = ok(
        &granlog(&["sweep", "plan", "sweep.json", "--out", "d"], &dir),
        "plan",
    );
    assert!(
        said.contains("planned 6 runs (2 points × 3 replicas)"),
        "{said}"
    );
    assert_eq!(states(&dir), vec!["missing"; 6]);
    let o = granlog(&["sweep", "status", "d"], &dir);
    assert_eq!(
        o.status.code(),
        Some(1),
        "status of an unfinished sweep exits 1"
    );
    assert!(ok(&granlog(&["sweep", "slurm", "d"], &dir), "slurm").contains("sweep.sbatch"));
    let script = std::fs::read_to_string(dir.join("d/slurm/sweep.sbatch")).unwrap();
    assert!(
        script.contains("#SBATCH --array=0-5\n") && script.contains("sweep run"),
        "{script}"
    );
    assert!(
        script.contains("--index \"$SLURM_ARRAY_TASK_ID\""),
        "{script}"
    );

    ok(
        &granlog(&["sweep", "run", "d", "--jobs", "2", "-q"], &dir),
        "run",
    );
    assert_eq!(states(&dir), vec!["complete"; 6]);
    assert!(granlog(&["sweep", "status", "d"], &dir).status.success());
    // Each log is the one `granlog run --config` of its config writes.
    let manifest = std::fs::read_to_string(dir.join("d/manifest.jsonl")).unwrap();
    let rows: Vec<serde_json::Value> = manifest
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(rows[4]["name"], "eps_star~0.8_seed~12");
    assert_eq!(rows[4]["seed"], 12);
    for k in [0, 4] {
        let config = format!("d/{}", rows[k]["config"].as_str().unwrap());
        let log = format!("d/{}", rows[k]["log"].as_str().unwrap());
        ok(
            &granlog(
                &[
                    "run",
                    "--config",
                    &config,
                    "--out",
                    "by-hand.mcap",
                    "--force",
                    "-q",
                ],
                &dir,
            ),
            "by hand",
        );
        assert!(
            std::fs::read(dir.join(&log)).unwrap()
                == std::fs::read(dir.join("by-hand.mcap")).unwrap(),
            "run {k}: the sweep's log is not the one made by hand"
        );
    }
    let o = granlog(&["sweep", "run", "d"], &dir);
    assert!(stderr(&o).contains("nothing to run"), "{}", stderr(&o));
    assert!(stderr(&granlog(&["sweep", "slurm", "d"], &dir)).contains("nothing to submit"));

    // A run killed while it writes: running while it runs, failed once killed; run
    // again, only it is redone, and its log is the same as before.
    let log3 = dir.join(rows[3]["log"].as_str().map(|l| format!("d/{l}")).unwrap());
    let reference = std::fs::read(&log3).unwrap();
    let before: Vec<_> = (0..6)
        .map(|k| modified(&dir.join(format!("d/{}", rows[k]["log"].as_str().unwrap()))))
        .collect();
    std::fs::remove_file(&log3).unwrap();
    let mut long =
        std::fs::read_to_string(dir.join("d").join(rows[3]["config"].as_str().unwrap())).unwrap();
    long = long.replace("\"until_cpp\": 30.0", "\"until_cpp\": 10000000.0");
    std::fs::write(dir.join("long.json"), long).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_granlog"))
        .args([
            "run",
            "--config",
            "long.json",
            "--out",
            log3.to_str().unwrap(),
            "-q",
        ])
        .current_dir(&*dir)
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(700));
    assert_eq!(states(&dir)[3], "running");
    let o = granlog(&["sweep", "run", "d", "--index", "3"], &dir);
    assert!(
        !o.status.success() && stderr(&o).contains("running already"),
        "{}",
        stderr(&o)
    );
    child.kill().unwrap();
    child.wait().unwrap();
    let st = status_json(&dir);
    assert_eq!(st["runs"][3]["state"], "failed", "{st}");
    assert!(
        st["runs"][3]["detail"].as_str().unwrap().contains("killed"),
        "{st}"
    );
    assert_eq!(st["totals"]["complete"], 5);
    ok(
        &granlog(
            &[
                "sweep",
                "slurm",
                "d",
                "--max-running",
                "4",
                "--time",
                "00:10:00",
            ],
            &dir,
        ),
        "slurm",
    );
    let script = std::fs::read_to_string(dir.join("d/slurm/sweep.sbatch")).unwrap();
    assert!(
        script.contains("#SBATCH --array=3%4\n") && script.contains("#SBATCH --time=00:10:00\n"),
        "{script}"
    );
    ok(&granlog(&["sweep", "run", "d", "-q"], &dir), "run again");
    assert_eq!(states(&dir), vec!["complete"; 6]);
    assert!(
        std::fs::read(&log3).unwrap() == reference,
        "the rerun's log differs"
    );
    for k in (0..6).filter(|&k| k != 3) {
        let p = dir.join(format!("d/{}", rows[k]["log"].as_str().unwrap()));
        assert_eq!(modified(&p), before[k], "run {k} was run again");
    }

    // A log of another config in a run's place is stale: left alone without --force.
    let log0 = dir.join(format!("d/{}", rows[0]["log"].as_str().unwrap()));
    std::fs::copy(
        dir.join(format!("d/{}", rows[1]["log"].as_str().unwrap())),
        &log0,
    )
    .unwrap();
    assert_eq!(states(&dir)[0], "stale");
    // ... and does not keep the runs beside it from running.
    let log5 = dir.join(format!("d/{}", rows[5]["log"].as_str().unwrap()));
    std::fs::remove_file(&log5).unwrap();
    let o = granlog(&["sweep", "run", "d"], &dir);
    assert_eq!(states(&dir)[5], "complete", "{}", stderr(&o));
    assert!(
        stderr(&o).contains("1 stale run left as it is, logs of another config"),
        "{}",
        stderr(&o)
    );
    assert!(
        !o.status.success() && stderr(&o).contains("--force"),
        "{}",
        stderr(&o)
    );
    ok(
        &granlog(&["sweep", "run", "d", "--force", "-q"], &dir),
        "run --force",
    );
    assert_eq!(states(&dir), vec!["complete"; 6]);

    // The ensemble: the mean and standard error of the replicas' own temperatures.
    ok(&granlog(&["sweep", "stats", "d"], &dir), "stats");
    let e: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("d/ensemble/ensemble.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(e["points"].as_array().unwrap().len(), 2);
    let mut per_replica: Vec<Vec<(f64, f64)>> = Vec::new();
    for row in &rows[3..6] {
        let mut samples = Vec::new();
        read_log(
            &dir.join(format!("d/{}", row["log"].as_str().unwrap())),
            |m| {
                if m.topic == Topic::Energy {
                    let s = m.energy().unwrap();
                    samples.push((s.t, s.temperature));
                }
                Ok(Flow::Continue)
            },
        )
        .unwrap();
        per_replica.push(samples);
    }
    let rows_t: Vec<&serde_json::Value> = e["temperature"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["point"] == 1)
        .collect();
    let common = per_replica[0]
        .iter()
        .filter(|(t, _)| per_replica.iter().all(|r| r.iter().any(|(u, _)| u == t)))
        .count();
    assert_eq!(rows_t.len(), common);
    for r in rows_t.iter().step_by(17) {
        let t = r["t"].as_f64().unwrap();
        let xs: Vec<f64> = per_replica
            .iter()
            .map(|rep| rep.iter().find(|(u, _)| *u == t).unwrap().1)
            .collect();
        let mean = xs.iter().sum::<f64>() / 3.0;
        let se = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 2.0 / 3.0).sqrt();
        assert!(
            (r["temperature"]["mean"].as_f64().unwrap() - mean).abs() <= 1e-14 * mean,
            "t = {t}"
        );
        let got = r["temperature"]["se"].as_f64().unwrap_or(0.0);
        assert!(
            (got - se).abs() <= 1e-9 * mean,
            "t = {t}: se {got} against {se}"
        );
        assert_eq!(r["replicas"], 3);
    }
    let csv = std::fs::read_to_string(dir.join("d/ensemble/temperature.csv")).unwrap();
    assert!(csv.starts_with(
        "restitution.eps_star,point,t,replicas,temperature,temperature_se,cpp,cpp_se\n"
    ));
    assert_eq!(
        csv.lines().count(),
        1 + e["temperature"].as_array().unwrap().len()
    );
    let drawn = ok(&granlog(&["sweep", "render", "d"], &dir), "render");
    for f in [
        "temperature.png",
        "temperature.svg",
        "parameter.png",
        "parameter.svg",
    ] {
        assert!(
            drawn.contains(f) && dir.join("d/ensemble").join(f).metadata().unwrap().len() > 1000,
            "{f}: {drawn}"
        );
    }
    // `granlog render` of a sweep directory draws the same.
    let drawn = ok(
        &granlog(&["render", "d", "--out", "pictures"], &dir),
        "render DIR",
    );
    assert!(
        drawn.contains("temperature.png") && dir.join("pictures/parameter.svg").exists(),
        "{drawn}"
    );
    let snaps = &e["snapshots"];
    assert_eq!(
        snaps.as_array().unwrap().len(),
        2 * 4,
        "snapshots 0..3 of both points"
    );
    assert!(snaps[3]["a2"]["se"].as_f64().is_some());
}

#[test]
fn bad_sweeps_are_refused_before_anything_runs() {
    let dir = temp_dir("sweep-bad");
    std::fs::write(
        dir.join("bad.json"),
        r#"{"vary": {"eta": [0.1, 0.7, 0.9]}}"#,
    )
    .unwrap();
    let o = granlog(&["sweep", "plan", "bad.json", "--out", "d"], &dir);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 2, "{err}");
    assert!(
        lines
            .iter()
            .all(|l| l.starts_with("granlog: sweep bad.json: point ")),
        "{err}"
    );
    assert!(
        !dir.join("d").exists(),
        "a refused sweep made its directory"
    );
    for (text, says) in [
        ("{", "EOF"),
        (r#"{"vary": {"seed": [1]}}"#, "replicas"),
        (r#"{"base": {"nn": 3}}"#, "nn"),
    ] {
        std::fs::write(dir.join("bad.json"), text).unwrap();
        let o = granlog(&["sweep", "plan", "bad.json", "--out", "d"], &dir);
        crate::common::assert_refused(&o, text);
        assert!(stderr(&o).contains(says), "{text}: {}", stderr(&o));
    }
    let o = granlog(&["sweep", "status", "nowhere"], &dir);
    crate::common::assert_refused(&o, "status of no sweep");
    assert!(stderr(&o).contains("not a planned sweep"), "{}", stderr(&o));
    std::fs::write(dir.join("s.json"), r#"{"base": {"n": 50}}"#).unwrap();
    ok(
        &granlog(&["sweep", "plan", "s.json", "--out", "e"], &dir),
        "plan",
    );
    let o = granlog(&["sweep", "run", "e", "--index", "1"], &dir);
    crate::common::assert_refused(&o, "index past the runs");
    std::fs::write(dir.join("t.json"), r#"{"base": {"n": 60}}"#).unwrap();
    let o = granlog(&["sweep", "plan", "t.json", "--out", "e"], &dir);
    crate::common::assert_refused(&o, "another sweep into the directory");
}

#[test]
fn a_signal_to_sweep_run_interrupts_its_runs_cleanly() {
    let dir = temp_dir("sweep-signal");
    std::fs::write(
        dir.join("long.json"),
        r#"{"base": {"n": 3000, "stop": {"until_cpp": 1e7}}, "vary": {"eta": [0.1, 0.2]}}"#,
    )
    .unwrap();
    ok(
        &granlog(&["sweep", "plan", "long.json", "--out", "d"], &dir),
        "plan",
    );
    let sweep = Command::new(env!("CARGO_BIN_EXE_granlog"))
        .args(["sweep", "run", "d", "--jobs", "2", "-q"])
        .current_dir(&*dir)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    while states(&dir) != ["running", "running"] {
        assert!(
            started.elapsed().as_secs() < 20,
            "the runs never ran: {:?}",
            states(&dir)
        );
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    // SIGINT to the sweep process alone (not its group, as `kill PID` does): the runs
    // are told, and end at once with finalized logs.
    let sent = Command::new("kill")
        .args(["-INT", &sweep.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let signalled = std::time::Instant::now();
    let out = sweep.wait_with_output().unwrap();
    assert!(signalled.elapsed().as_secs() < 10, "the runs went on");
    assert_eq!(
        out.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let st = status_json(&dir);
    for r in st["runs"].as_array().unwrap() {
        assert_eq!(r["state"], "failed", "{st}");
        assert!(
            r["detail"].as_str().unwrap().contains("ended interrupted"),
            "{st}"
        );
    }
}
