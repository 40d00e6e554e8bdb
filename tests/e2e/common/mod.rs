//! Helpers shared by the end-to-end tests.
#![allow(dead_code)]

use granlog::config::{Config, RecordConfig, StopConfig};
use granlog::log::Snapshot;
use granlog::physics::restitution::Law;
use granlog::run::observer::{CollisionEvent, EnergySample, Observer, RunEnd, StateView};
use granlog::Result;

/// Keeps everything a run reports, in memory.
#[derive(Default)]
pub struct Collector {
    pub collisions: Vec<CollisionEvent>,
    pub samples: Vec<EnergySample>,
    pub snapshots: Vec<Snapshot>,
    pub end: Option<RunEnd>,
}

impl Observer for Collector {
    fn collision(&mut self, e: &CollisionEvent) -> Result<()> {
        self.collisions.push(*e);
        Ok(())
    }
    fn sample(&mut self, s: &EnergySample) -> Result<()> {
        self.samples.push(s.clone());
        Ok(())
    }
    fn snapshot(&mut self, index: u64, s: &StateView) -> Result<()> {
        self.snapshots.push(Snapshot::from_state(index, s));
        Ok(())
    }
    fn finish(&mut self, end: &RunEnd) -> Result<()> {
        self.end = Some(end.clone());
        Ok(())
    }
}

/// Runs `config`, recording it into `path` (overwritten), and returns what the run
/// reported.
pub fn record(path: &std::path::Path, config: &Config) -> Collector {
    let mut c = Collector::default();
    let recorder = granlog::log::Recorder::create(path, true).unwrap();
    granlog::run::simulate(
        config,
        &mut (recorder, &mut c),
        &granlog::run::Control::default(),
    )
    .unwrap();
    c
}

/// Every collision record of the log at `path`, in order, with what the log does not
/// store derived (ε; at the compact level t and g, from a replay).
pub fn records(path: &std::path::Path) -> Vec<granlog::log::CollisionRecord> {
    use granlog::log::Topic;
    let mut out = Vec::new();
    let mut config = None;
    let mut resolver = None;
    granlog::log::read_log(path, |m| {
        match m.topic {
            Topic::Run => {
                if let Some(c) = granlog::analysis::replay::start_config(path, m)? {
                    config = Some(c);
                }
            }
            Topic::Snapshots if resolver.is_none() => {
                let s = m.snapshot().unwrap();
                let c = config.as_ref().unwrap();
                resolver = Some(granlog::analysis::records::Resolver::new(c, &s));
            }
            Topic::Collisions => {
                let mut b = m.collisions().unwrap();
                resolver.as_mut().unwrap().resolve(&mut b).unwrap();
                out.extend((0..b.len()).map(|k| b.get(k)));
            }
            _ => {}
        }
        Ok(granlog::log::Flow::Continue)
    })
    .unwrap();
    out
}

/// A small config: `n` disks at `eta` with `law`, to `cpp` collisions per particle.
pub fn small(n: u64, eta: f64, law: Law, cpp: f64, seed: u64) -> Config {
    Config {
        n,
        eta,
        seed,
        restitution: law,
        stop: StopConfig {
            until_cpp: Some(cpp),
            ..StopConfig::default()
        },
        record: RecordConfig {
            sample_dt: Some(1.0),
            samples_per_decade: Some(10),
            log_t_min: 0.01,
            snapshot_every_cpp: Some(cpp / 4.0),
            collisions: Default::default(),
        },
        ..Config::default()
    }
}

/// A fresh temporary directory for one test, removed when the test passes (kept, to be
/// looked at, when it fails).
pub fn temp_dir(name: &str) -> TempDir {
    let dir = std::env::temp_dir().join(format!("granlog-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    TempDir(dir)
}

/// A test's directory; see [`temp_dir`].
pub struct TempDir(std::path::PathBuf);

impl std::ops::Deref for TempDir {
    type Target = std::path::Path;
    fn deref(&self) -> &std::path::Path {
        &self.0
    }
}

impl AsRef<std::path::Path> for TempDir {
    fn as_ref(&self) -> &std::path::Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// Copies the MCAP log `src` to `dst`, passing each `/collisions` message through `edit`.
pub fn rewrite(
    src: &std::path::Path,
    dst: &std::path::Path,
    mut edit: impl FnMut(&mut granlog::log::CollisionBatch),
) {
    rewrite_messages(src, dst, |topic, data| {
        if topic == "/collisions" {
            let mut b = granlog::log::CollisionBatch::decode(data).unwrap();
            edit(&mut b);
            b.encode(data);
        }
    })
}

/// Copies the MCAP log `src` to `dst`, passing every message's bytes through `edit`
/// with its topic.
pub fn rewrite_messages(
    src: &std::path::Path,
    dst: &std::path::Path,
    mut edit: impl FnMut(&str, &mut Vec<u8>),
) {
    copy_log(src, dst, true, |m| {
        let mut data = m.data.to_vec();
        edit(&m.channel.topic, &mut data);
        Some(data)
    });
}

/// Copies the MCAP log `src` to `dst` message by message (as written: a snapshot's pieces
/// one by one), each as `each` gives its bytes, or left out where it gives `None`; then
/// finalizes the copy, or (`finish` false) only closes its chunks, leaving a file without
/// summary or footer, as a killed writer leaves it.
pub fn copy_log(
    src: &std::path::Path,
    dst: &std::path::Path,
    finish: bool,
    mut each: impl FnMut(&mcap::Message) -> Option<Vec<u8>>,
) {
    let bytes = std::fs::read(src).unwrap();
    let file = std::io::BufWriter::new(std::fs::File::create(dst).unwrap());
    let mut w = mcap::WriteOptions::new()
        .profile("granlog")
        .create(file)
        .unwrap();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let mut m = m.unwrap();
        if let Some(data) = each(&m) {
            m.data = std::borrow::Cow::Owned(data);
            w.write(&m).unwrap();
        }
    }
    if finish {
        w.finish().unwrap();
    } else {
        w.flush().unwrap();
        w.into_inner().into_inner().unwrap();
    }
}

/// Starts a run that would go on for ever (`granlog run` of `n` disks to 10⁷ collisions
/// per particle) writing `out` in `dir`, and lets it run for `ms` milliseconds: for tests
/// that signal or kill it.
pub fn start_long_run(dir: &std::path::Path, out: &str, n: u32, ms: u64) -> std::process::Child {
    let n = n.to_string();
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_granlog"))
        .args(["run", "--out", out, "--n", &n, "--until-cpp", "1e7", "-q"])
        .current_dir(dir)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(ms));
    child
}

/// Runs the `granlog` command with `args` in `dir`.
pub fn granlog(args: &[&str], dir: &std::path::Path) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_granlog"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("granlog runs")
}

/// A command's stderr as text.
pub fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Asserts that `o` is a refusal: exit code 2 and one line on stderr starting
/// "granlog: " (`what` names the case in a failure).
pub fn assert_refused(o: &std::process::Output, what: &str) {
    let err = stderr(o);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{what}: status {:?}, stderr {err}",
        o.status
    );
    assert_eq!(
        err.trim_end().lines().count(),
        1,
        "{what}: not one line: {err}"
    );
    assert!(err.starts_with("granlog: "), "{what}: {err}");
}

/// `granlog info FILE --json`, parsed.
pub fn info_json(file: &str, dir: &std::path::Path) -> serde_json::Value {
    let o = granlog(&["info", file, "--json"], dir);
    serde_json::from_slice(&o.stdout).expect("info prints JSON")
}
