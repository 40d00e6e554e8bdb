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
use granlog::analysis::pieces::{collision_pieces, Piece, PieceOptions};
use granlog::analysis::stats::{log_stats, StatsOptions};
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

fn piece_dict(py: Python<'_>, p: Piece) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    let b = p.batch;
    d.set_item("index", p.index.into_pyarray(py))?;
    d.set_item("t", b.t.into_pyarray(py))?;
    d.set_item("i", b.i.into_pyarray(py))?;
    d.set_item("j", b.j.into_pyarray(py))?;
    d.set_item("g", b.g.into_pyarray(py))?;
    d.set_item("eps", b.eps.into_pyarray(py))?;
    Ok(d)
}

/// The collision records with t0 <= t <= t1, in run order, in pieces of about `size`
/// records (`granlog::analysis::pieces`: through the chunk index on `threads` threads
/// when the log has one): read on threads of their own, at most two pieces ahead, so
/// memory stays bounded over a log of any size.
#[pyclass]
struct CollisionPieces {
    rx: Option<Mutex<Receiver<Result<Piece, Error>>>>,
}

#[pymethods]
impl CollisionPieces {
    #[new]
    #[pyo3(signature = (path, t0, t1, size, threads=0))]
    fn new(path: PathBuf, t0: f64, t1: f64, size: usize, threads: usize) -> Self {
        let (tx, rx) = sync_channel::<Result<Piece, Error>>(2);
        let mut options = PieceOptions {
            t0,
            t1,
            size: size.max(1),
            ..PieceOptions::default()
        };
        if threads > 0 {
            options.threads = threads;
        }
        std::thread::spawn(move || {
            let read = collision_pieces(&path, &options, |p| {
                // Python let go of the iterator: stop.
                if tx.send(Ok(p)).is_ok() {
                    Flow::Continue
                } else {
                    Flow::Stop
                }
            });
            if let Err(e) = read {
                let _ = tx.send(Err(e));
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
            Ok(Ok(piece)) => Ok(Some(piece_dict(py, piece)?)),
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
#[pyo3(signature = (path, bins_per_decade=5, marks_cpp=Vec::new(), times=Vec::new()))]
fn stats(
    py: Python<'_>,
    path: PathBuf,
    bins_per_decade: u32,
    marks_cpp: Vec<f64>,
    times: Vec<f64>,
) -> PyResult<String> {
    if bins_per_decade == 0 || bins_per_decade > 1000 {
        return Err(PyValueError::new_err(format!(
            "bins_per_decade: must lie in [1, 1000], got {bins_per_decade}"
        )));
    }
    // Said with the argument's Python name, not the command's flag.
    let named = |python: &'static str| {
        move |e: Error| match e {
            Error::Argument { message, .. } => {
                PyValueError::new_err(format!("{python}: {message}"))
            }
            e => py_err(e),
        }
    };
    granlog::analysis::stats::check_times(&times).map_err(named("times"))?;
    granlog::analysis::stats::check_marks(&marks_cpp).map_err(named("marks_cpp"))?;
    let options = StatsOptions {
        bins_per_decade,
        marks_cpp: marks_cpp.clone(),
        ..StatsOptions::default()
    };
    let mut s = py
        .detach(|| log_stats(&path, &options, |_| {}))
        .map_err(py_err)?;
    // As `granlog stats --marks`: marks that no snapshot answers are an error, unless
    // times are asked for too.
    if let Some((message, true)) = granlog::analysis::stats::unanswered_marks(&s, &marks_cpp) {
        if times.is_empty() {
            return Err(LogError::new_err(format!("{}: {message}", path.display())));
        }
    }
    py.detach(|| granlog::analysis::stats::add_states_at(&path, &mut s, &times, &options))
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
