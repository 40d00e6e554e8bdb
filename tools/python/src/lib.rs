//! `granlog._granlog`: the binding under the Python package `granlog`
//! (`python/granlog/__init__.py` builds the user-facing API on it). Everything is done by
//! the granlog library — reading and checking the log, decoding the columns, exact
//! replay, statistics — and handed to Python as numpy arrays (moved, not copied) or JSON
//! text.

use std::path::PathBuf;
use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::Mutex;

use numpy::IntoPyArray;
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use granlog::analysis::export::{for_each_frame, Frames};
use granlog::analysis::records::Resolver;
use granlog::analysis::stats::{log_stats, StatsOptions};
use granlog::config::CollisionLevel;
use granlog::log::collisions::Columns as Kind;
use granlog::log::{read_log, Flow, Snapshot, Topic};
use granlog::Error;

/// A granlog error as a Python exception: I/O as OSError, the rest as ValueError, with
/// granlog's one-line message.
fn py_err(e: Error) -> PyErr {
    match e {
        Error::Io { .. } => PyOSError::new_err(e.to_string()),
        e => LogError::new_err(e.to_string()),
    }
}

/// What one pass over the log says of it: the start message, the end message, the
/// status, the counts and every energy sample, as a dict (samples as numpy columns).
#[pyfunction]
fn read_summary<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let mut cols: [Vec<f64>; 8] = Default::default();
    let (mut counts, mut grid) = (Vec::new(), Vec::new());
    let mut heads: (Vec<u64>, Vec<f64>, Vec<u64>) = Default::default();
    let summary = py
        .detach(|| {
            read_log(&path, |m| {
                match m.topic {
                    Topic::Energy => {
                        let s = m.energy().map_err(|e| Error::bad_log(&path, e))?;
                        for (c, v) in cols.iter_mut().zip([
                            s.t,
                            s.temperature,
                            s.kinetic_energy,
                            s.collisions_per_particle,
                            s.dissipated,
                            s.momentum[0],
                            s.momentum[1],
                            s.events as f64,
                        ]) {
                            c.push(v);
                        }
                        counts.push(s.collisions);
                        grid.push(s.grid);
                    }
                    Topic::Snapshots => {
                        // Its header only (every layout: version, count, collisions,
                        // time, index; docs/format.md), the columns when asked for.
                        let d = m.data;
                        let word = |at: usize| {
                            d.get(at..at + 8)
                                .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
                                .ok_or_else(|| Error::bad_log(&path, "a short /snapshots message"))
                        };
                        heads.2.push(word(8)?);
                        heads.1.push(f64::from_bits(word(16)?));
                        heads.0.push(word(24)?);
                    }
                    _ => {}
                }
                Ok(Flow::Continue)
            })
        })
        .map_err(py_err)?;
    let d = PyDict::new(py);
    let json = |v: &Option<serde_json::Value>| v.as_ref().map(|v| v.to_string());
    d.set_item("start", json(&summary.start))?;
    d.set_item(
        "end",
        summary
            .end
            .as_ref()
            .map(|e| serde_json::to_string(e).expect("the end message serialises")),
    )?;
    d.set_item("complete", summary.complete())?;
    d.set_item("finalized", summary.finalized)?;
    d.set_item("damage", summary.damage.clone())?;
    d.set_item("first_collision", summary.first_collision)?;
    d.set_item("collisions", summary.collisions)?;
    d.set_item("library", summary.library.clone())?;
    let energy = PyDict::new(py);
    let names = [
        "t",
        "T",
        "kinetic",
        "cpp",
        "dissipated",
        "px",
        "py",
        "events",
    ];
    for (name, c) in names.into_iter().zip(cols) {
        energy.set_item(name, c.into_pyarray(py))?;
    }
    energy.set_item("collisions", counts.into_pyarray(py))?;
    energy.set_item("grid", grid)?;
    d.set_item("energy", energy)?;
    let snaps = PyDict::new(py);
    snaps.set_item("index", heads.0.into_pyarray(py))?;
    snaps.set_item("t", heads.1.into_pyarray(py))?;
    snaps.set_item("collisions", heads.2.into_pyarray(py))?;
    d.set_item("snapshots", snaps)?;
    Ok(d)
}

/// What the reading thread hands the decoding thread.
enum Raw {
    /// The run's config, from the start message.
    Config(Box<granlog::config::Config>),
    /// The log's first snapshot, where the records' derived columns start from.
    First(Box<granlog::log::Snapshot>),
    /// A `/collisions` message.
    Batch(Vec<u8>),
}

/// Columns of collision records gathered for Python: the run indices and the records.
struct Columns {
    index: Vec<u64>,
    batch: granlog::log::CollisionBatch,
}

impl Columns {
    fn with_capacity(n: usize) -> Self {
        Columns {
            index: Vec::with_capacity(n),
            batch: granlog::log::CollisionBatch::with_capacity(n),
        }
    }

    fn len(&self) -> usize {
        self.index.len()
    }

    fn into_dict(self, py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
        let d = PyDict::new(py);
        let b = self.batch;
        d.set_item("index", self.index.into_pyarray(py))?;
        d.set_item("t", b.t.into_pyarray(py))?;
        d.set_item("i", b.i.into_pyarray(py))?;
        d.set_item("j", b.j.into_pyarray(py))?;
        d.set_item("g", b.g.into_pyarray(py))?;
        d.set_item("eps", b.eps.into_pyarray(py))?;
        Ok(d)
    }
}

/// The collision records with t0 <= t <= t1, in run order, in pieces of about `size`
/// records: the log is read on a thread of its own, at most two pieces ahead, so memory
/// stays bounded over a log of any size; the pass stops at the first record past t1.
#[pyclass]
struct CollisionPieces {
    rx: Option<Mutex<Receiver<Result<Columns, Error>>>>,
}

#[pymethods]
impl CollisionPieces {
    #[new]
    fn new(path: PathBuf, t0: f64, t1: f64, size: usize) -> Self {
        let (tx, rx) = sync_channel::<Result<Columns, Error>>(2);
        let size = size.max(1);
        // Two stages on two threads: the reader (CRCs, decompression, the log's own
        // checks) hands the raw batches on; the decoder unshuffles them into pieces.
        let (raw_tx, raw_rx) = sync_channel::<Raw>(64);
        let reader_path = path.clone();
        let reader = std::thread::spawn(move || {
            // Batches before the window can be skipped only when a record's ε follows
            // from its own g (no TC model) and the log stores its times (not compact).
            let mut skip_early = false;
            let mut started = false;
            read_log(&reader_path, |m| {
                let bad = |e| Error::bad_log(&reader_path, e);
                let sent = match m.topic {
                    Topic::Run => match granlog::analysis::replay::start_config(&reader_path, m)? {
                        Some(c) => {
                            skip_early = c.restitution.tc().is_none()
                                && c.record.collisions == CollisionLevel::Full;
                            raw_tx.send(Raw::Config(Box::new(c)))
                        }
                        None => Ok(()),
                    },
                    Topic::Snapshots if !started => {
                        started = true;
                        raw_tx.send(Raw::First(Box::new(m.snapshot().map_err(bad)?)))
                    }
                    Topic::Collisions => {
                        // Batches wholly before the window are not even copied (only when
                        // the window has a start).
                        if skip_early && t0 > f64::NEG_INFINITY {
                            let head = granlog::log::CollisionBatch::peek(m.data).map_err(bad)?;
                            if head.span.is_some_and(|(_, last)| last < t0) {
                                return Ok(Flow::Continue);
                            }
                        }
                        raw_tx.send(Raw::Batch(m.data.to_vec()))
                    }
                    _ => Ok(()),
                };
                // The decoder hung up (past the window, or Python let go): stop.
                Ok(match sent {
                    Ok(()) => Flow::Continue,
                    Err(_) => Flow::Stop,
                })
            })
        });
        std::thread::spawn(move || {
            let capacity = size + 4096;
            let mut piece = Columns::with_capacity(capacity);
            let mut decoded = || -> Result<(), Error> {
                let mut b = granlog::log::CollisionBatch::default();
                let bad = |e| Error::bad_log(&path, e);
                let mut config = None;
                let mut resolver: Option<Resolver> = None;
                for raw in raw_rx.iter() {
                    let data = match raw {
                        Raw::Config(c) => {
                            config = Some(*c);
                            continue;
                        }
                        Raw::First(snap) => {
                            if let Some(c) = &config {
                                resolver = Some(Resolver::new(c, &snap));
                            }
                            continue;
                        }
                        Raw::Batch(data) => data,
                    };
                    let resolver = resolver
                        .as_mut()
                        .ok_or_else(|| bad("collision records before the first snapshot".into()))?;
                    let replayed = |m: granlog::analysis::replay::Mismatch| {
                        bad(format!("the log does not replay: {m}"))
                    };
                    let head = granlog::log::CollisionBatch::peek(&data).map_err(bad)?;
                    let whole = head.span.is_some_and(|(a, z)| a >= t0 && z <= t1);
                    if whole && head.columns == Kind::Full {
                        // The whole batch in the window: decoded straight onto the piece,
                        // its derived column filled in there.
                        let from = piece.batch.len();
                        let (first, n) =
                            granlog::log::CollisionBatch::decode_append(&data, &mut piece.batch)
                                .map_err(bad)?;
                        resolver
                            .resolve_from(&mut piece.batch, from)
                            .map_err(replayed)?;
                        piece.index.extend(first..first + n as u64);
                    } else {
                        b.clear(0);
                        b.first_index = granlog::log::CollisionBatch::decode_append(&data, &mut b)
                            .map_err(bad)?
                            .0;
                        resolver.resolve(&mut b).map_err(replayed)?;
                        let n = b.len();
                        let mut k = 0;
                        if whole {
                            // A compact batch wholly in the window, replayed.
                            piece.index.extend(b.first_index..b.first_index + n as u64);
                            let p = &mut piece.batch;
                            p.t.extend_from_slice(&b.t);
                            p.i.extend_from_slice(&b.i);
                            p.j.extend_from_slice(&b.j);
                            p.g.extend_from_slice(&b.g);
                            p.eps.extend_from_slice(&b.eps);
                            k = n;
                        }
                        for k in k..n {
                            let t = b.t[k];
                            if t > t1 {
                                return Ok(());
                            }
                            if t >= t0 {
                                piece.index.push(b.first_index + k as u64);
                                piece.batch.push(b.get(k));
                            }
                        }
                    }
                    if piece.len() >= size {
                        let full = std::mem::replace(&mut piece, Columns::with_capacity(capacity));
                        if tx.send(Ok(full)).is_err() {
                            return Ok(()); // Python let go of the iterator
                        }
                    }
                }
                Ok(())
            };
            let mut result = decoded();
            drop(raw_rx);
            // The reader's verdict (damage is no error: what was read is given).
            if let Err(e) = reader.join().expect("the reader thread does not panic") {
                result = result.and(Err(e));
            }
            match result {
                Ok(()) if piece.len() > 0 => {
                    let _ = tx.send(Ok(piece));
                }
                Ok(()) => {}
                Err(e) => {
                    let _ = tx.send(Err(e));
                }
            }
        });
        CollisionPieces {
            rx: Some(Mutex::new(rx)),
        }
    }

    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__<'py>(&mut self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(rx) = self.rx.as_ref() else {
            return Ok(None);
        };
        let next = py.detach(|| rx.lock().expect("one reader at a time").recv());
        match next {
            Ok(Ok(piece)) => Ok(Some(piece.into_dict(py)?)),
            Ok(Err(e)) => {
                self.rx = None;
                Err(py_err(e))
            }
            Err(_) => {
                self.rx = None;
                Ok(None)
            }
        }
    }
}

fn state_dict<'py>(py: Python<'py>, s: Snapshot) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("index", s.index)?;
    d.set_item("t", s.time)?;
    d.set_item("collisions", s.collisions)?;
    d.set_item("x", s.x.into_pyarray(py))?;
    d.set_item("y", s.y.into_pyarray(py))?;
    d.set_item("vx", s.vx.into_pyarray(py))?;
    d.set_item("vy", s.vy.into_pyarray(py))?;
    d.set_item("x_ref", s.x_ref.into_pyarray(py))?;
    d.set_item("y_ref", s.y_ref.into_pyarray(py))?;
    d.set_item("t_ref", s.t_ref.into_pyarray(py))?;
    d.set_item("n_coll", s.n_coll.into_pyarray(py))?;
    Ok(d)
}

/// The log's snapshot with this index, whole.
#[pyfunction]
fn snapshot<'py>(py: Python<'py>, path: PathBuf, index: u64) -> PyResult<Bound<'py, PyDict>> {
    let mut found = None;
    py.detach(|| {
        for_each_frame(&path, &Frames::Snapshots(Some(vec![index])), |_, s| {
            found = Some(s.clone());
            Ok(())
        })
    })
    .map_err(py_err)?;
    state_dict(py, found.expect("for_each_frame names a missing snapshot"))
}

/// The exact state at time t, as `granlog replay --at` rebuilds it.
#[pyfunction]
fn state_at<'py>(py: Python<'py>, path: PathBuf, t: f64) -> PyResult<Bound<'py, PyDict>> {
    let (_, s) = py
        .detach(|| granlog::analysis::replay::state_at(&path, t))
        .map_err(py_err)?;
    state_dict(py, s)
}

/// `granlog stats LOG --json`, as JSON text.
#[pyfunction]
#[pyo3(signature = (path, bins_per_decade=5, marks_cpp=Vec::new()))]
fn stats(
    py: Python<'_>,
    path: PathBuf,
    bins_per_decade: u32,
    marks_cpp: Vec<f64>,
) -> PyResult<String> {
    let options = StatsOptions {
        bins_per_decade,
        marks_cpp,
        ..StatsOptions::default()
    };
    let s = py
        .detach(|| log_stats(&path, &options, |_| {}))
        .map_err(py_err)?;
    Ok(serde_json::to_string(&s).expect("stats serialise"))
}

pyo3::create_exception!(
    _granlog,
    LogError,
    PyValueError,
    "A file that is not a readable granlog log, or a request it cannot answer (one line)."
);

#[pymodule]
fn _granlog(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("LogError", m.py().get_type::<LogError>())?;
    m.add_function(wrap_pyfunction!(read_summary, m)?)?;
    m.add_function(wrap_pyfunction!(snapshot, m)?)?;
    m.add_function(wrap_pyfunction!(state_at, m)?)?;
    m.add_function(wrap_pyfunction!(stats, m)?)?;
    m.add_class::<CollisionPieces>()?;
    m.add("VERSION", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
