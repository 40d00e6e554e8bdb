//! Nothing a user asked to keep is overwritten, nothing impossible runs (issue 17): outputs
//! compared with inputs by inode, two writers of one output, a killed `--force` run,
//! hostile configs, signals during the set-up, full disks for every writing command, and
//! `diff` at zero tolerance. (Damaged and mutated logs: tests/damage.rs, tests/mutation.rs.)

use std::process::Command;

use crate::common::{assert_refused, granlog, info_json, stderr, temp_dir};

const QUICK: &[&str] = &["--n", "300", "--until-cpp", "5", "-q"];

fn run(dir: &std::path::Path, out: &str, extra: &[&str]) {
    let o = granlog(&[&["run", "--out", out][..], QUICK, extra].concat(), dir);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}

#[cfg(unix)]
#[test]
fn a_hard_or_symbolic_link_of_the_input_is_the_input() {
    let dir = temp_dir("links");
    run(&dir, "x.mcap", &[]);
    let before = std::fs::read(dir.join("x.mcap")).unwrap();
    std::fs::hard_link(dir.join("x.mcap"), dir.join("y.mcap")).unwrap();
    std::os::unix::fs::symlink(dir.join("x.mcap"), dir.join("z.mcap")).unwrap();
    for alias in ["y.mcap", "z.mcap", "./x.mcap"] {
        let o = granlog(
            &[
                "run",
                "--resume",
                "x.mcap",
                "--out",
                alias,
                "--force",
                "--until-cpp",
                "10",
                "-q",
            ],
            &dir,
        );
        assert_refused(&o, alias);
        assert!(stderr(&o).contains("would overwrite"), "{}", stderr(&o));
        let o = granlog(&["recover", "x.mcap", alias, "--force"], &dir);
        assert_refused(&o, alias);
        let o = granlog(
            &["replay", "x.mcap", "--at", "1", "--out", alias, "--force"],
            &dir,
        );
        assert_refused(&o, alias);
    }
    assert_eq!(std::fs::read(dir.join("x.mcap")).unwrap(), before);
    // Nor may the partial file of the output be the input.
    std::fs::copy(dir.join("x.mcap"), dir.join("w.mcap.partial")).unwrap();
    let o = granlog(
        &[
            "run",
            "--from",
            "w.mcap.partial",
            "--out",
            "w.mcap",
            "--force",
            "-q",
        ],
        &dir,
    );
    assert_refused(&o, "partial = input");
}

#[cfg(unix)]
#[test]
fn two_writers_of_one_output_cannot_both_succeed_and_a_killed_force_run_keeps_the_old_log() {
    let dir = temp_dir("two-writers");
    run(&dir, "s.mcap", &["--seed", "3"]);
    let old = std::fs::read(dir.join("s.mcap")).unwrap();
    // A long --force run over it, killed: the old log is untouched, the partial named.
    let mut child = Command::new(env!("CARGO_BIN_EXE_granlog"))
        .args([
            "run",
            "--out",
            "s.mcap",
            "--force",
            "--n",
            "1000",
            "--until-cpp",
            "1e7",
            "-q",
        ])
        .current_dir(&dir)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(600));
    // Meanwhile a second writer of the same output is refused at once.
    let o = granlog(
        &[&["run", "--out", "s.mcap", "--force"][..], QUICK].concat(),
        &dir,
    );
    assert_refused(&o, "second writer");
    assert!(stderr(&o).contains("is locked"), "{}", stderr(&o));
    child.kill().unwrap();
    child.wait().unwrap();
    assert_eq!(
        std::fs::read(dir.join("s.mcap")).unwrap(),
        old,
        "the old log was touched"
    );
    let v = info_json("s.mcap.partial", &dir);
    assert_eq!(v["complete"], false);
    // The killed run's partial log is recoverable, and is not overwritten without --force.
    let o = granlog(&["recover", "s.mcap.partial", "r.mcap"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let o = granlog(&["replay", "r.mcap", "--verify"], &dir);
    assert_eq!(o.status.code(), Some(0));
    std::fs::remove_file(dir.join("s.mcap")).unwrap();
    let o = granlog(&[&["run", "--out", "s.mcap"][..], QUICK].concat(), &dir);
    assert_refused(&o, "partial left by a killed run");
    assert!(
        stderr(&o).contains("granlog recover s.mcap.partial"),
        "{}",
        stderr(&o)
    );
    run(&dir, "s.mcap", &["--force"]);
    assert!(!dir.join("s.mcap.partial").exists());
}

#[test]
fn hostile_configs_are_refused_before_anything_runs() {
    let dir = temp_dir("hostile");
    std::fs::write(dir.join("array.json"), "[300, 0.2]").unwrap();
    std::fs::write(dir.join("nested.json"), r#"{"stop": [1, 2]}"#).unwrap();
    let cases: &[&[&str]] = &[
        &["--eta", "1e-20"],
        &["--eta", "1e-15"],
        &["--n", "200", "--eta", "1e-8"], // 22 000 samples per collision at dt = 10
        &["--sample-dt", "1e-12"],
        &["--sample-dt", "5e-324"],
        &["--snapshot-every-cpp", "1e-9"],
        &["--n", "200", "--t0", "1e-12"], // the default grid: 1900 samples per collision
        &["--t0", "1e-300"],
        &["--until-time", "1e10", "--sample-dt", "1"],
        &["--config", "array.json"],
        &["--config", "nested.json"],
        &["--config", "/dev/zero"],
        &["--config", "."],
    ];
    for (k, case) in cases.iter().enumerate() {
        let out = format!("h{k}.mcap");
        let o = granlog(&[&["run", "--out", &out, "-q"][..], case].concat(), &dir);
        assert_refused(&o, &format!("{case:?}"));
        assert!(!dir.join(&out).exists() && !dir.join(format!("{out}.partial")).exists());
    }
    for (key, value) in [("sigma", "1e100"), ("mass", "1e-308"), ("sigma", "1e-200")] {
        std::fs::write(dir.join("scale.json"), format!("{{\"{key}\": {value}}}")).unwrap();
        let o = granlog(
            &["run", "--config", "scale.json", "--no-record", "-q"],
            &dir,
        );
        assert_refused(&o, &format!("{key} = {value}"));
    }
}

#[test]
fn a_very_dilute_gas_gets_a_grid_its_disks_can_afford() {
    // eta = 1e-6, N = 200: 2.5-sigma cells would be 25 million (400 MB); the grid is
    // capped at 8 cells per disk (and 4096), and the memory estimate counts it.
    let dir = temp_dir("dilute");
    let o = granlog(
        &[
            "run",
            "--n",
            "200",
            "--eta",
            "1e-6",
            "--sample-dt",
            "none",
            "--until-cpp",
            "2",
            "--json",
            "--out",
            "d.mcap",
            "-q",
        ],
        &dir,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["peak_rss_bytes"].as_u64().unwrap() < 60 << 20, "{v}");
    let cells = info_json("d.mcap", &dir)["derived"]["cells_per_side"]
        .as_u64()
        .unwrap();
    assert!(cells * cells <= 8 * 200 + 4096, "{cells} cells per side");
    let o = granlog(&["replay", "d.mcap", "--verify"], &dir);
    assert_eq!(o.status.code(), Some(0));
}

#[cfg(unix)]
#[test]
fn a_signal_during_the_set_up_ends_the_run_at_once_and_leaves_nothing() {
    // N = 10^6: the placement and first predictions take seconds; SIGINT after 0.3 s.
    let dir = temp_dir("setup-signal");
    let started = std::time::Instant::now();
    let child = Command::new(env!("CARGO_BIN_EXE_granlog"))
        .args([
            "run",
            "--out",
            "big.mcap",
            "--n",
            "1000000",
            "--until-cpp",
            "1",
            "-q",
        ])
        .current_dir(&dir)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(300));
    assert!(Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap()
        .success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    assert!(stderr(&o).contains("during the set-up"), "{}", stderr(&o));
    // It stopped in the set-up, not after it (which takes seconds here, more than the
    // whole bound on any machine that runs the rest of the suite in minutes).
    assert!(started.elapsed().as_secs_f64() < 30.0);
    assert!(!dir.join("big.mcap").exists() && !dir.join("big.mcap.partial").exists());
    // An output that cannot be made is refused before any set-up.
    let o = granlog(
        &["run", "--out", "no/such/dir/x.mcap", "--n", "1000000", "-q"],
        &dir,
    );
    assert_refused(&o, "unwritable");
    assert!(stderr(&o).contains("no/such/dir/x.mcap:"), "{}", stderr(&o));
}

#[cfg(target_os = "linux")]
#[test]
fn a_full_disk_leaves_no_half_table_and_says_so() {
    let dir = temp_dir("full-tables");
    run(&dir, "l.mcap", &[]);
    let exe = env!("CARGO_BIN_EXE_granlog");
    // Files of at most 4 kB (ulimit counts 1024-byte blocks): the state of 300 disks
    // is 25 kB, a table of the statistics more than that.
    let limited = |command: &str| {
        Command::new("sh")
            .args(["-c", &format!("ulimit -f 4; exec {exe} {command}")])
            .current_dir(&dir)
            .output()
            .unwrap()
    };
    let o = limited("replay l.mcap --at 2 --out state.csv");
    assert_refused(&o, "replay --out on a full disk");
    assert!(stderr(&o).contains("File too large"), "{}", stderr(&o));
    assert!(!dir.join("state.csv").exists() && !dir.join("state.csv.partial").exists());
    let o = limited("stats l.mcap --csv tables --marks 0");
    assert_refused(&o, "stats --csv on a full disk");
    for e in std::fs::read_dir(dir.join("tables")).unwrap() {
        let name = e.unwrap().file_name().into_string().unwrap();
        assert!(!name.ends_with(".partial"), "{name} left behind");
        let size = std::fs::metadata(dir.join("tables").join(&name))
            .unwrap()
            .len();
        assert!(size > 0, "{name} is empty");
    }
    let o = granlog(
        &["run", "--out", "/dev/full", "--force", "-q", "--n", "300"],
        &dir,
    );
    assert_refused(&o, "/dev/full");
    assert!(
        stderr(&o).contains("No space left on device"),
        "{}",
        stderr(&o)
    );
}

/// Copies the log `src` to `dst` message by message, passing each through `edit`
/// (topic, message), then finalizes the copy.
fn copy_editing(
    src: &std::path::Path,
    dst: &std::path::Path,
    mut edit: impl FnMut(&str, &mut mcap::Message),
) {
    let bytes = std::fs::read(src).unwrap();
    let file = std::io::BufWriter::new(std::fs::File::create(dst).unwrap());
    let mut w = mcap::WriteOptions::new()
        .profile("granlog")
        .create(file)
        .unwrap();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let mut m = m.unwrap();
        let topic = m.channel.topic.clone();
        edit(&topic, &mut m);
        w.write(&m).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn diff_at_zero_tolerance_tells_minus_zero_from_zero_and_compares_message_times() {
    let dir = temp_dir("diff-zero");
    run(&dir, "a.mcap", &[]);
    // The start sample has dissipated exactly 0.0: the copy says -0.0.
    let mut first = true;
    copy_editing(&dir.join("a.mcap"), &dir.join("b.mcap"), |topic, m| {
        if topic == "/energy" && first {
            first = false;
            let text = String::from_utf8(m.data.to_vec()).unwrap();
            let edited = text.replacen("\"dissipated\":0.0", "\"dissipated\":-0.0", 1);
            assert_ne!(edited, text, "{text}");
            m.data = std::borrow::Cow::Owned(edited.into_bytes());
        }
    });
    let o = granlog(&["diff", "a.mcap", "b.mcap"], &dir);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains("dissipated 0.0 vs -0.0"));
    // Within a tolerance, -0.0 and 0.0 are the same number.
    let o = granlog(&["diff", "a.mcap", "b.mcap", "--abs", "1e-300"], &dir);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    // An unedited copy is equal; one whose first sample's log time moved by 1 ns is not,
    // unless log_time is ignored.
    copy_editing(&dir.join("a.mcap"), &dir.join("c.mcap"), |_, _| {});
    let o = granlog(&["diff", "a.mcap", "c.mcap"], &dir);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let mut first = true;
    copy_editing(&dir.join("a.mcap"), &dir.join("d.mcap"), |topic, m| {
        if topic == "/energy" && first {
            first = false;
            m.log_time += 1;
        }
    });
    let o = granlog(&["diff", "a.mcap", "d.mcap"], &dir);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("differs in log or publish time"), "{out}");
    // Told as the times they stand for (format 4: t's bits), the first sample's t = 0
    // against the next number after it, not as raw bit patterns.
    assert!(out.contains("MCAP log_time t = 0.0 vs t = 5e-324"), "{out}");
    let o = granlog(&["diff", "a.mcap", "d.mcap", "--ignore", "log_time"], &dir);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
}

/// `granlog recover k.mcap.partial k.mcap`, the obvious call after a killed run, would
/// write the recovered log as k.mcap.partial, its own input: refused, the partial file
/// untouched; recovered to another name it verifies.
#[test]
fn recovering_a_partial_file_to_its_own_final_name_is_refused() {
    let dir = temp_dir("recover-own-partial");
    let mut child = crate::common::start_long_run(&dir, "k.mcap", 2000, 1500);
    child.kill().unwrap();
    child.wait().unwrap();
    let partial = std::fs::read(dir.join("k.mcap.partial")).unwrap();
    assert!(
        partial.len() > 10_000,
        "the killed run wrote {} bytes",
        partial.len()
    );
    let o = granlog(&["recover", "k.mcap.partial", "k.mcap"], &dir);
    assert_refused(&o, "k.mcap.partial");
    assert!(stderr(&o).contains("is the input"), "{}", stderr(&o));
    assert_eq!(std::fs::read(dir.join("k.mcap.partial")).unwrap(), partial);
    assert!(!dir.join("k.mcap").exists());
    let o = granlog(&["recover", "k.mcap.partial", "k2.mcap"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let o = granlog(&["replay", "k2.mcap", "--verify"], &dir);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}
