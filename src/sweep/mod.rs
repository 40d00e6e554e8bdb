//! Ensembles and sweeps: a sweep file expanded into runs ([`plan`]), the sweep directory
//! that holds its manifest, configs and logs (this module), what each run's log says of
//! it ([`status`]), and statistics over the replicas of each parameter point
//! ([`ensemble`]) and their pictures ([`render`]). Every run is an ordinary `granlog run` of an ordinary config, so its
//! log is byte-identical to the same run launched by hand. Uses the config, the log
//! reader and the analysis (statistics of one log).
//!
//! A sweep directory:
//!
//! ```text
//! DIR/sweep.json        the sweep file, as planned
//! DIR/manifest.jsonl    one run per line: index, name, point, replica, seed, params, config, log
//! DIR/configs/NAME.json each run's whole config (`granlog run --config` it to rerun by hand)
//! DIR/logs/NAME.mcap    each run's log, once it has run
//! ```

pub mod ensemble;
pub mod plan;
pub mod render;
pub mod status;

use std::path::{Path, PathBuf};

use crate::config::Config;
use crate::error::{Error, Result};
use crate::output::write_whole;

pub use plan::{Plan, PlannedRun, SlurmSettings, SweepFile};

/// The manifest's file name in a sweep directory.
pub const MANIFEST: &str = "manifest.jsonl";
/// The sweep file's copy in a sweep directory.
pub const SWEEP_FILE: &str = "sweep.json";

/// A planned sweep on disk.
#[derive(Debug, Clone)]
pub struct SweepDir {
    /// The directory.
    pub dir: PathBuf,
    /// The sweep file it was planned from.
    pub sweep: SweepFile,
    /// Its runs, in index order.
    pub runs: Vec<PlannedRun>,
}

fn dir_error(dir: &Path, message: impl Into<String>) -> Error {
    Error::Sweep {
        source: dir.display().to_string(),
        problems: vec![message.into()],
    }
}

fn manifest_text(runs: &[PlannedRun]) -> String {
    let mut text = String::new();
    for r in runs {
        text.push_str(&serde_json::to_string(r).expect("a run serialises"));
        text.push('\n');
    }
    text
}

impl SweepDir {
    /// Writes `plan` into `dir` (made if missing): the sweep file, the manifest and every
    /// run's config. A directory that holds another sweep (another sweep file or
    /// manifest) is refused: it would mix two sweeps' logs. Planning the same sweep
    /// again changes nothing.
    pub fn write(plan: &Plan, dir: &Path) -> Result<SweepDir> {
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |error| Error::Io { path, error }
        };
        let manifest = manifest_text(&plan.runs);
        let sweep_text =
            serde_json::to_string_pretty(&plan.sweep).expect("a sweep serialises") + "\n";
        let at = dir.join(MANIFEST);
        // The Slurm settings change no run: a sweep planned again with other ones is
        // the same sweep (its sweep.json takes the new settings).
        let runs_of = |s: &SweepFile| SweepFile {
            slurm: None,
            ..s.clone()
        };
        let same_sweep = match SweepFile::from_file(&dir.join(SWEEP_FILE)) {
            Ok(old) => runs_of(&old) == runs_of(&plan.sweep),
            Err(_) => true, // no sweep file yet: the manifest decides
        };
        match std::fs::read_to_string(&at) {
            Ok(old) if old == manifest && same_sweep => {}
            Ok(_) => {
                return Err(dir_error(
                    dir,
                    "holds another sweep (its sweep.json or manifest.jsonl differs): plan \
                     into a new directory, or remove this one",
                ))
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(io(&at)(e)),
        }
        for sub in ["configs", "logs"] {
            std::fs::create_dir_all(dir.join(sub)).map_err(io(&dir.join(sub)))?;
        }
        // The configs without a sync each (10⁴ of them in a second, not in ten): each
        // written under a partial name and renamed, so none is ever cut, and one that
        // holds its text already is left alone. Their directory is synced once; the
        // manifest, synced, comes last.
        for (run, config) in plan.runs.iter().zip(&plan.configs) {
            let text = config.to_json_pretty() + "\n";
            let path = dir.join(&run.config);
            if std::fs::read(&path).is_ok_and(|old| old == text.as_bytes()) {
                continue;
            }
            let partial = crate::output::partial_path(&path);
            std::fs::write(&partial, &text)
                .and_then(|()| std::fs::rename(&partial, &path))
                .map_err(io(&path))?;
        }
        if let Ok(d) = std::fs::File::open(dir.join("configs")) {
            let _ = d.sync_all();
        }
        write_whole(&dir.join(SWEEP_FILE), true, sweep_text.as_bytes())?;
        // The manifest last: a directory with a manifest has all its configs.
        write_whole(&at, true, manifest.as_bytes())?;
        Ok(SweepDir {
            dir: dir.to_path_buf(),
            sweep: plan.sweep.clone(),
            runs: plan.runs.clone(),
        })
    }

    /// Opens a planned sweep directory.
    pub fn open(dir: &Path) -> Result<SweepDir> {
        let at = dir.join(MANIFEST);
        let text = std::fs::read_to_string(&at).map_err(|e| {
            if e.kind() == std::io::ErrorKind::NotFound {
                dir_error(
                    dir,
                    "no manifest.jsonl: not a planned sweep (granlog sweep plan SWEEP --out DIR)",
                )
            } else {
                Error::Io {
                    path: at.clone(),
                    error: e,
                }
            }
        })?;
        let mut runs = Vec::new();
        for (k, line) in text.lines().enumerate() {
            let run: PlannedRun = serde_json::from_str(line)
                .map_err(|e| dir_error(dir, format!("manifest.jsonl line {}: {e}", k + 1)))?;
            if run.index != k {
                return Err(dir_error(
                    dir,
                    format!(
                        "manifest.jsonl line {}: index {}, not {k}",
                        k + 1,
                        run.index
                    ),
                ));
            }
            for p in [&run.config, &run.log] {
                if Path::new(p).is_absolute() || p.split('/').any(|c| c == "..") {
                    return Err(dir_error(
                        dir,
                        format!("manifest.jsonl line {}: {p} is outside the sweep", k + 1),
                    ));
                }
            }
            runs.push(run);
        }
        if runs.is_empty() {
            return Err(dir_error(dir, "manifest.jsonl lists no run"));
        }
        let sweep = SweepFile::from_file(&dir.join(SWEEP_FILE))?;
        Ok(SweepDir {
            dir: dir.to_path_buf(),
            sweep,
            runs,
        })
    }

    /// The run with this index.
    pub fn run(&self, index: usize) -> Result<&PlannedRun> {
        self.runs.get(index).ok_or_else(|| {
            Error::argument(
                "index",
                format!(
                    "the sweep has runs 0 to {}, not {index}",
                    self.runs.len() - 1
                ),
            )
        })
    }

    /// A run's config file.
    pub fn config_path(&self, run: &PlannedRun) -> PathBuf {
        self.dir.join(&run.config)
    }

    /// A run's config, as planned.
    pub fn config(&self, run: &PlannedRun) -> Result<Config> {
        Config::from_file(&self.config_path(run))
    }

    /// A run's log.
    pub fn log_path(&self, run: &PlannedRun) -> PathBuf {
        self.dir.join(&run.log)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sweep_directory_round_trips_and_refuses_another_sweep() {
        let dir = std::env::temp_dir().join(format!("granlog-sweepdir-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let sweep = SweepFile::from_json(
            r#"{"base": {"n": 200}, "vary": {"eta": [0.1, 0.2]}, "replicas": 3, "seed": 5}"#,
            "t",
        )
        .unwrap();
        let plan = sweep.plan("t").unwrap();
        SweepDir::write(&plan, &dir).unwrap();
        let back = SweepDir::open(&dir).unwrap();
        assert_eq!(back.runs, plan.runs);
        assert_eq!(back.sweep, sweep);
        assert_eq!(back.config(&back.runs[4]).unwrap(), plan.configs[4]);
        SweepDir::write(&plan, &dir).unwrap(); // the same sweep again: fine
        let other = SweepFile::from_json(r#"{"vary": {"eta": [0.3]}}"#, "t").unwrap();
        let e = SweepDir::write(&other.plan("t").unwrap(), &dir)
            .unwrap_err()
            .to_string();
        assert!(e.contains("another sweep"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
