//! The parallel engine (`granlog run --threads P`) against the serial one: the same log,
//! byte for byte, for every law, a gas that clusters and rebuilds its grid, a resumed
//! run, stops, samples and snapshots that fall between edge events, and more threads
//! than cores; the brute-force next collision and the invariant checks on two threads.

use std::path::Path;

use crate::common::{granlog, small, stderr, temp_dir};
use granlog::engine::parallel::ParallelEngine;
use granlog::engine::{Engine, Event, Stepper};
use granlog::physics::restitution::Law;
use granlog::run::init::initial_state;
use granlog::run::observer::StopReason;
use granlog::run::{Control, Simulation};
use granlog::Config;

/// Records `config` on `threads` threads into `path`; returns why the run stopped.
fn record(path: &Path, config: &Config, threads: usize, control: &Control) -> StopReason {
    let mut recorder = granlog::log::Recorder::create(path, true).unwrap();
    Simulation::new(config)
        .unwrap()
        .with_threads(threads)
        .run(&mut recorder, control)
        .unwrap()
        .stop_reason
}

/// Records `config` on 1 thread and on each of `threads`, and asserts the logs are the
/// same bytes; `what` names the case. Returns why the serial run stopped.
fn same_bytes(
    dir: &Path,
    what: &str,
    config: &Config,
    threads: &[usize],
    control: &Control,
) -> StopReason {
    let serial = dir.join(format!("{what}-1.mcap"));
    let reason = record(&serial, config, 1, control);
    let bytes = std::fs::read(&serial).unwrap();
    for &p in threads {
        let path = dir.join(format!("{what}-{p}.mcap"));
        record(&path, config, p, control);
        assert!(
            std::fs::read(&path).unwrap() == bytes,
            "{what}: the log of {p} threads differs from the serial one (granlog diff {} {})",
            serial.display(),
            path.display()
        );
    }
    reason
}

/// A gas wide enough for eight strips (296 columns at η = 0.1), recorded densely: a
/// sample every 0.05 and a snapshot every 0.3 collisions per particle.
fn wide(law: Law, cpp: f64) -> Config {
    let mut c = small(70_000, 0.1, law, cpp, 5);
    c.record.sample_dt = Some(0.05);
    c.record.snapshot_every_cpp = Some(0.3);
    c
}

fn strips(config: &Config, threads: usize) -> usize {
    let engine = Engine::new(config, &initial_state(config).unwrap());
    ParallelEngine::new(engine, threads).map_or(1, |p| p.strips())
}

#[test]
fn every_law_records_the_same_bytes_on_1_2_3_and_8_threads() {
    let dir = temp_dir("parallel-laws");
    let laws = [
        ("elastic", Law::Elastic),
        ("constant", Law::Constant { eps: 0.8, tc: None }),
        ("step", Law::PAPER),
        ("viscoelastic", Law::Viscoelastic { beta: 5e-4 }),
        (
            "tc",
            Law::Constant {
                eps: 0.6,
                tc: Some(0.01),
            },
        ),
    ];
    assert_eq!(strips(&wide(Law::Elastic, 1.0), 8), 8);
    for (i, (name, law)) in laws.into_iter().enumerate() {
        // Eight threads (more than this machine's cores) for two of the laws: it is slow
        // on two cores.
        let threads: &[usize] = if i < 2 { &[2, 3, 8] } else { &[2, 3] };
        same_bytes(&dir, name, &wide(law, 1.0), threads, &Control::default());
    }
}

#[test]
fn a_clustering_gas_that_rebuilds_its_grid_records_the_same_bytes() {
    let dir = temp_dir("parallel-cluster");
    // Dilute and strongly inelastic: the first review widens the cells (a new partition
    // into strips), and clusters crowd the cells (their side tables) as it cools.
    let mut config = small(80_000, 0.03, Law::Constant { eps: 0.5, tc: None }, 3.0, 11);
    config.record.snapshot_every_cpp = Some(1.5);
    config.record.sample_dt = Some(0.5);
    same_bytes(&dir, "cluster", &config, &[2, 3], &Control::default());
    let o = granlog(
        &[
            "info",
            "--json",
            dir.join("cluster-2.mcap").to_str().unwrap(),
        ],
        &dir,
    );
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn stops_samples_and_snapshots_fall_where_they_do_serially() {
    let dir = temp_dir("parallel-stops");
    // A stop at a time between two events; a stop at a collision count that is no
    // multiple of anything; a stop on the temperature floor (checked after every
    // collision, on the running energy).
    let mut by_time = wide(Law::PAPER, 50.0);
    by_time.stop.until_time = Some(0.3217);
    let reason = same_bytes(&dir, "time", &by_time, &[2], &Control::default());
    assert_eq!(reason, StopReason::Time);
    let mut by_count = wide(Law::PAPER, 0.77777);
    by_count.record.snapshot_every_cpp = Some(0.1234);
    let reason = same_bytes(&dir, "count", &by_count, &[2], &Control::default());
    assert_eq!(reason, StopReason::CollisionsPerParticle);
    let mut floor = wide(Law::Constant { eps: 0.3, tc: None }, 50.0);
    floor.stop.t_floor = Some(0.9);
    let reason = same_bytes(&dir, "floor", &floor, &[2], &Control::default());
    assert_eq!(reason, StopReason::TemperatureFloor);
}

#[test]
fn a_resumed_run_records_the_same_bytes() {
    let dir = temp_dir("parallel-resume");
    let config = wide(Law::PAPER, 0.6);
    std::fs::write(dir.join("c.json"), config.to_json_pretty()).unwrap();
    let run = |args: &[&str]| {
        let o = granlog(args, &dir);
        assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
    };
    run(&["run", "--config", "c.json", "--out", "half.mcap", "-q"]);
    for p in ["1", "2"] {
        let out = format!("rest-{p}.mcap");
        run(&[
            "run",
            "--resume",
            "half.mcap",
            "--until-cpp",
            "1.2",
            "--out",
            &out,
            "--threads",
            p,
            "-q",
        ]);
    }
    assert!(
        std::fs::read(dir.join("rest-1.mcap")).unwrap()
            == std::fs::read(dir.join("rest-2.mcap")).unwrap(),
        "the resumed run on two threads differs from the serial one"
    );
}

#[test]
fn checks_pass_on_two_threads_and_change_nothing() {
    let dir = temp_dir("parallel-checks");
    let control = Control {
        check_every: Some(7000),
        ..Control::default()
    };
    same_bytes(&dir, "checked", &wide(Law::PAPER, 0.5), &[2], &control);
    // The checks passed on two threads (a failed one would end the run so).
    let reason = record(
        &dir.join("again-2.mcap"),
        &wide(Law::PAPER, 0.5),
        2,
        &control,
    );
    assert_eq!(reason, StopReason::CollisionsPerParticle);
}

/// The next collision of the parallel engine, after it has settled, is the one brute
/// force finds from its state: on a dilute gas (700 disks, 98 columns, two strips until
/// the first review widens the cells) and a denser one (5000 disks, two strips).
#[test]
fn every_collision_is_the_one_brute_force_finds_next_on_two_threads() {
    for (n, eta, collisions) in [(700, 0.01, 400), (5000, 0.1, 10)] {
        let config = small(n, eta, Law::PAPER, 1e9, 3);
        let engine = Engine::new(&config, &initial_state(&config).unwrap());
        let bx = engine.periodic_box();
        let mut engine = ParallelEngine::new(engine, 2).expect("two strips");
        assert_eq!(engine.strips(), 2);
        for done in 0..collisions {
            engine.settle();
            let disks = engine.state().disk_states();
            let (t, i, j) =
                crate::physics::next_collision_brute_force(&disks, &bx, config.sigma, engine.now());
            let ev = loop {
                match engine.next_event() {
                    Event::Collision(ev) => break ev,
                    Event::Scheduled(_) => {}
                    Event::Exhausted => panic!("out of events"),
                }
            };
            assert_eq!(
                (ev.i as usize, ev.j as usize),
                (i, j),
                "n = {n}, collision {done}"
            );
            assert!(
                (ev.t - t).abs() <= 1e-9 * (1.0 + t),
                "n = {n}, collision {done}"
            );
        }
    }
}

#[test]
fn a_grid_too_narrow_for_two_strips_runs_serially() {
    let config = small(2000, 0.1, Law::PAPER, 1.0, 1);
    assert_eq!(strips(&config, 2), 1);
    let dir = temp_dir("parallel-narrow");
    same_bytes(&dir, "narrow", &config, &[2], &Control::default());
}

/// The lanes a `granlog run` used, from the counts it prints with GRANLOG_LANE_STATS.
fn lanes_used(args: &[&str], dir: &Path) -> usize {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_granlog"))
        .args(args)
        .current_dir(dir)
        .env("GRANLOG_LANE_STATS", "1")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stderr)
        .lines()
        .filter(|l| l.starts_with("lane "))
        .count()
}

#[test]
fn without_threads_a_million_disks_use_two_and_fewer_one() {
    let dir = temp_dir("parallel-default");
    fn run(n: &str) -> Vec<&str> {
        vec!["run", "-q", "--n", n, "--until-cpp", "0.01", "--no-record"]
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    // Two, unless other programs keep a core busy (the other tests of this suite, say):
    // then one, and a note says so.
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_granlog"))
        .args(run("1000000"))
        .current_dir(&dir)
        .env("GRANLOG_LANE_STATS", "1")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    let big = err.lines().filter(|l| l.starts_with("lane ")).count();
    let noted = err.contains("granlog: note: other programs keep");
    assert_eq!(big, if cores >= 2 && !noted { 2 } else { 0 }, "{err}");
    if noted {
        assert!(
            err.contains("running on 1 thread (--threads P to choose"),
            "{err}"
        );
    }
    assert_eq!(lanes_used(&run("200000"), &dir), 0);
    let mut told = run("1000000");
    told.extend(["--threads", "1"]);
    assert_eq!(lanes_used(&told, &dir), 0);
}

#[test]
fn threads_past_the_strips_or_the_cores_are_said_and_not_started() {
    let dir = temp_dir("parallel-capped");
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    // N = 2·10⁴ at η = 0.1: a grid of 158 columns, four strips of 36 at most.
    let args = |threads: &'static str, n: &'static str| {
        vec![
            "run",
            "--json",
            "-q",
            "--n",
            n,
            "--until-cpp",
            "2",
            "--no-record",
            "--threads",
            threads,
        ]
    };
    let run = |a: &[&str]| {
        let o = granlog(a, &dir);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let json: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        (json["threads"].as_u64().unwrap(), stderr(&o))
    };
    let (threads, said) = run(&args("255", "20000"));
    assert_eq!(threads, 4);
    assert!(
        said.contains("--threads 255: the grid (158 cells wide) holds 4 strips")
            && said.contains("running on 4 threads"),
        "{said}"
    );
    assert_eq!(said.contains("4 threads on"), cores < 4, "{said}");
    assert_eq!(lanes_used(&args("255", "20000"), &dir), 4);
    // Too narrow for two strips: one thread, and the user is told.
    let (threads, said) = run(&args("2", "2000"));
    assert_eq!(threads, 1);
    assert!(said.contains("holds 1 strip of"), "{said}");
    assert_eq!(lanes_used(&args("2", "2000"), &dir), 0);
    // As asked: not a word.
    let (threads, said) = run(&args("2", "20000"));
    assert_eq!(
        (threads, said.contains("warning")),
        (2, cores < 2),
        "{said}"
    );
}
