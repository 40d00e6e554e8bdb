//! `granlog export`: extended XYZ, CSV and the Foxglove companion, from the log alone.
//! (Read back by ASE and validated against Foxglove's published schemas in `.ci/run`,
//! with tools/python/check_export.py.)

use crate::common::{assert_refused, granlog, stderr, temp_dir};

fn ok(dir: &std::path::Path, args: &[&str]) -> String {
    let o = granlog(args, dir);
    assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The XYZ frames are the snapshots, positions and velocities to the bit; a frame at a
/// time is the exact state `replay --at` gives; the CSV is plain (header then rows) with
/// its metadata beside it.
#[test]
fn xyz_and_csv_hold_the_states_to_the_bit() {
    let dir = temp_dir("export");
    ok(
        &dir,
        &[
            "run",
            "--n",
            "600",
            "--until-cpp",
            "20",
            "--snapshot-every-cpp",
            "10",
            "--out",
            "a.mcap",
            "-q",
        ],
    );
    ok(
        &dir,
        &["export", "a.mcap", "--format", "xyz", "--out", "a.xyz"],
    );
    let text = std::fs::read_to_string(dir.join("a.xyz")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let frames = lines.len() / 602;
    assert_eq!(lines.len(), frames * 602);
    assert_eq!(frames, 3, "snapshots at 2C/N = 0, 10, 20");
    let mut snaps = Vec::new();
    granlog::log::read_log(&dir.join("a.mcap"), |m| {
        if m.topic == granlog::log::Topic::Snapshots {
            snaps.push(m.snapshot().unwrap());
        }
        Ok(granlog::log::Flow::Continue)
    })
    .unwrap();
    for (f, snap) in snaps.iter().enumerate() {
        let head = lines[f * 602 + 1];
        assert!(head.contains(&format!("Time={:?}", snap.time)), "{head}");
        assert!(
            head.contains("pbc=\"T T F\"") && head.starts_with("Lattice=\""),
            "{head}"
        );
        for k in 0..600 {
            let v: Vec<&str> = lines[f * 602 + 2 + k].split(' ').collect();
            let bits = |i: usize| v[i].parse::<f64>().unwrap().to_bits();
            assert_eq!(v[0], "X");
            assert_eq!(bits(1), snap.x[k].to_bits());
            assert_eq!(bits(2), snap.y[k].to_bits());
            assert_eq!(bits(4), snap.vx[k].to_bits());
            assert_eq!(bits(5), snap.vy[k].to_bits());
            assert_eq!(v[7], k.to_string());
        }
    }
    // A state between snapshots: the export at a time is replay's state, as plain CSV.
    ok(
        &dir,
        &[
            "export", "a.mcap", "--format", "csv", "--at", "7.5", "--out", "s.csv",
        ],
    );
    ok(&dir, &["replay", "a.mcap", "--at", "7.5", "--out", "r.csv"]);
    let csv = std::fs::read_to_string(dir.join("s.csv")).unwrap();
    assert!(csv.starts_with("id,x,y,vx,vy\n0,"), "{}", &csv[..40]);
    assert_eq!(csv, std::fs::read_to_string(dir.join("r.csv")).unwrap());
    assert_eq!(csv.lines().count(), 601);
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("s.json")).unwrap()).unwrap();
    let (_, state) = granlog::analysis::replay::state_at(&dir.join("a.mcap"), 7.5).unwrap();
    assert_eq!(meta["collisions"], state.collisions);
    assert_eq!(meta["t"].as_f64(), Some(7.5));
    // The run's physics, as the log's config has it.
    let cpp = 2.0 * state.collisions as f64 / 600.0;
    assert_eq!(meta["collisions_per_particle"].as_f64(), Some(cpp));
    let config = &crate::common::info_json("a.mcap", &dir)["config"];
    for key in ["eta", "t0", "seed", "restitution"] {
        assert_eq!(meta[key], config[key], "{key}");
    }
    assert_eq!(meta["restitution"]["law"], "step");
    ok(
        &dir,
        &[
            "export", "a.mcap", "--format", "xyz", "--at", "7.5", "--out", "t.xyz",
        ],
    );
    let first = std::fs::read_to_string(dir.join("t.xyz")).unwrap();
    let row: Vec<&str> = first.lines().nth(2).unwrap().split(' ').collect();
    assert_eq!(
        row[1].parse::<f64>().unwrap().to_bits(),
        state.x[0].to_bits()
    );
}

/// Bad requests are one line and exit 2, and leave no file.
#[test]
fn export_refuses_what_it_cannot_do() {
    let dir = temp_dir("export-bad");
    ok(
        &dir,
        &[
            "run",
            "--n",
            "300",
            "--until-cpp",
            "5",
            "--out",
            "a.mcap",
            "-q",
        ],
    );
    for (args, what) in [
        (
            &["export", "a.mcap", "--format", "csv", "--out", "s.csv"][..],
            "csv without a state",
        ),
        (
            &[
                "export",
                "a.mcap",
                "--format",
                "csv",
                "--snapshots",
                "0",
                "--out",
                "-",
            ][..],
            "standard output",
        ),
        (
            &["export", "a.mcap", "--format", "xyz", "--out", "-"][..],
            "xyz to standard output",
        ),
        (
            &[
                "export", "a.mcap", "--format", "csv", "--at", "1,2", "--out", "s.csv",
            ],
            "csv of two",
        ),
        (
            &[
                "export",
                "a.mcap",
                "--format",
                "xyz",
                "--snapshots",
                "7",
                "--out",
                "s.xyz",
            ],
            "no snapshot 7",
        ),
        (
            &[
                "export", "a.mcap", "--format", "xyz", "--at", "-1", "--out", "s.xyz",
            ],
            "negative time",
        ),
        (
            &["export", "a.mcap", "--format", "xyz", "--out", "a.mcap"],
            "over the log",
        ),
        (
            &[
                "export", "a.mcap", "--format", "xyz", "--at", "1e9", "--out", "s.xyz",
            ],
            "past the end",
        ),
    ] {
        let o = granlog(args, &dir);
        assert_refused(&o, what);
    }
    for f in ["s.csv", "s.xyz", "s.json", "-", "-.json"] {
        assert!(!dir.join(f).exists(), "{f} left behind");
    }
    // The refusal of standard output suggests what does write there only for CSV (replay
    // writes CSV, not XYZ).
    let o = granlog(&["export", "a.mcap", "--format", "xyz", "--out", "-"], &dir);
    assert!(
        stderr(&o).contains("give a file name") && !stderr(&o).contains("replay"),
        "{}",
        stderr(&o)
    );
}

/// The Foxglove companion: its own MCAP file, in time order, with the disks of every
/// snapshot to scale, every energy sample and the collision bins.
#[test]
fn the_foxglove_companion_holds_scenes_energy_and_rates() {
    let dir = temp_dir("export-foxglove");
    ok(
        &dir,
        &[
            "run",
            "--n",
            "400",
            "--until-cpp",
            "20",
            "--snapshot-every-cpp",
            "10",
            "--out",
            "a.mcap",
            "-q",
        ],
    );
    ok(
        &dir,
        &[
            "export", "a.mcap", "--format", "foxglove", "--out", "f.mcap",
        ],
    );
    let bytes = std::fs::read(dir.join("f.mcap")).unwrap();
    let (mut counts, mut last) = (std::collections::BTreeMap::new(), 0u64);
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        assert!(m.log_time >= last, "log_time goes back");
        last = m.log_time;
        *counts.entry(m.channel.topic.clone()).or_insert(0) += 1;
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        if m.channel.topic == "/disks" {
            assert_eq!(
                m.channel.schema.as_ref().unwrap().name,
                "foxglove.SceneUpdate"
            );
            assert_eq!(v["entities"][0]["cylinders"].as_array().unwrap().len(), 400);
        }
    }
    let samples = crate::common::info_json("a.mcap", &dir)["samples"]
        .as_u64()
        .unwrap();
    assert_eq!(counts["/disks"], 3);
    assert_eq!(counts["/energy"], samples);
    assert!(
        counts["/collisions"] > 3 && counts["/log"] >= 1,
        "{counts:?}"
    );
    // A resumed log's companion plots the samples' own kinetic energy and dissipation
    // (which include what was dissipated before it), not values derived from T0.
    ok(
        &dir,
        &[
            "run",
            "--resume",
            "a.mcap",
            "--until-cpp",
            "30",
            "--out",
            "b.mcap",
            "-q",
        ],
    );
    ok(
        &dir,
        &[
            "export", "b.mcap", "--format", "foxglove", "--out", "g.mcap",
        ],
    );
    let recorded: Vec<(f64, f64)> = {
        let mut v = Vec::new();
        granlog::log::read_log(&dir.join("b.mcap"), |m| {
            if m.topic == granlog::log::Topic::Energy {
                let s = m.energy().unwrap();
                v.push((s.kinetic_energy, s.dissipated));
            }
            Ok(granlog::log::Flow::Continue)
        })
        .unwrap();
        v
    };
    let bytes = std::fs::read(dir.join("g.mcap")).unwrap();
    let plotted: Vec<(f64, f64)> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == "/energy")
        .map(|m| {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            (
                v["kinetic_energy"].as_f64().unwrap(),
                v["dissipated"].as_f64().unwrap(),
            )
        })
        .collect();
    assert_eq!(plotted, recorded);
    assert!(recorded[0].1 > 0.0);
}

/// The CSV's metadata file beside it replaces nothing without --force: a config saved as
/// `state.json` survives `export --format csv --out state.csv`.
#[test]
fn the_csv_metadata_overwrites_no_file_without_force() {
    let dir = temp_dir("export-csv-side");
    ok(
        &dir,
        &[
            "run",
            "--n",
            "200",
            "--until-cpp",
            "2",
            "-q",
            "--out",
            "a.mcap",
        ],
    );
    std::fs::write(dir.join("state.json"), "{\"n\": 200}\n").unwrap();
    let export = |extra: &[&str]| {
        let mut a = vec![
            "export",
            "a.mcap",
            "--format",
            "csv",
            "--snapshots",
            "0",
            "--out",
            "state.csv",
        ];
        a.extend_from_slice(extra);
        granlog(&a, &dir)
    };
    let o = export(&[]);
    assert_refused(&o, "state.json exists");
    assert!(!dir.join("state.csv").exists(), "the table was written");
    assert_eq!(
        std::fs::read_to_string(dir.join("state.json")).unwrap(),
        "{\"n\": 200}\n"
    );
    let o = export(&["--force"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(std::fs::read_to_string(dir.join("state.json"))
        .unwrap()
        .contains("\"collisions\""));
    // A table named .json would be its own metadata.
    let o = granlog(
        &[
            "export",
            "a.mcap",
            "--format",
            "csv",
            "--snapshots",
            "0",
            "--out",
            "t.json",
        ],
        &dir,
    );
    assert_refused(&o, "another extension");
    // Table and metadata both there (an earlier export): both named.
    let o = export(&[]);
    assert_refused(&o, "state.csv and state.json");
    assert!(
        stderr(&o).contains("--force overwrites them"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn an_export_of_a_cut_log_says_so_and_gives_what_it_holds() {
    let dir = temp_dir("export-cut");
    ok(
        &dir,
        &[
            "run",
            "--n",
            "600",
            "--until-cpp",
            "20",
            "--snapshot-every-cpp",
            "4",
            "--out",
            "a.mcap",
            "-q",
        ],
    );
    let bytes = std::fs::read(dir.join("a.mcap")).unwrap();
    std::fs::write(dir.join("cut.mcap"), &bytes[..bytes.len() * 7 / 10]).unwrap();
    let o = granlog(
        &["export", "cut.mcap", "--format", "xyz", "--out", "cut.xyz"],
        &dir,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("granlog: warning: cut.mcap is not finalized"),
        "{}",
        stderr(&o)
    );
    let frames = std::fs::read_to_string(dir.join("cut.xyz"))
        .unwrap()
        .lines()
        .count()
        / 602;
    assert!((1..6).contains(&frames), "{frames} frames from the cut log");
    // The whole log exports without a word on stderr.
    let o = granlog(
        &["export", "a.mcap", "--format", "xyz", "--out", "a.xyz"],
        &dir,
    );
    assert_eq!(o.status.code(), Some(0));
    assert!(stderr(&o).is_empty(), "{}", stderr(&o));
}
