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
use granlog::analysis::stats::{log_stats, StatsOptions};
use granlog::log::{read_log, Flow, Snapshot, Topic};
use granlog::Error;

/// A granlog error as a Python exception: I/O as OSError, the rest as ValueError, with
/// granlog's one-line message.
fn py_err(e: Error) -> PyErr {
    match e {
        Error::Io { .. } => PyOSError::new_err(e.to_string()),
        e => PyValueError::new_err(e.to_string()),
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
                        let s = m.snapshot().map_err(|e| Error::bad_log(&path, e))?;
                        heads.0.push(s.index);
                        heads.1.push(s.time);
                        heads.2.push(s.collisions);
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

/// Columns of collision records gathered for Python.
#[derive(Default)]
struct Columns {
    index: Vec<u64>,
    t: Vec<f64>,
    i: Vec<u32>,
    j: Vec<u32>,
    g: Vec<f64>,
    eps: Vec<f64>,
}

impl Columns {
    fn with_capacity(n: usize) -> Self {
        Columns {
            index: Vec::with_capacity(n),
            t: Vec::with_capacity(n),
            i: Vec::with_capacity(n),
            j: Vec::with_capacity(n),
            g: Vec::with_capacity(n),
            eps: Vec::with_capacity(n),
        }
    }

    fn len(&self) -> usize {
        self.t.len()
    }

    fn into_dict(self, py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("index", self.index.into_pyarray(py))?;
        d.set_item("t", self.t.into_pyarray(py))?;
        d.set_item("i", self.i.into_pyarray(py))?;
        d.set_item("j", self.j.into_pyarray(py))?;
        d.set_item("g", self.g.into_pyarray(py))?;
        d.set_item("eps", self.eps.into_pyarray(py))?;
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
        std::thread::spawn(move || {
            let capacity = size + 4096;
            let mut piece = Columns::with_capacity(capacity);
            let result = read_log(&path, |m| {
                if m.topic != Topic::Collisions {
                    return Ok(Flow::Continue);
                }
                let b = m.collisions().map_err(|e| Error::bad_log(&path, e))?;
                if b.t.last().is_some_and(|&t| t < t0) {
                    return Ok(Flow::Continue);
                }
                let whole =
                    b.t.first().is_some_and(|&t| t >= t0) && b.t.last().is_some_and(|&t| t <= t1);
                if whole {
                    // The whole batch in the window: its columns as they are.
                    piece
                        .index
                        .extend(b.first_index..b.first_index + b.len() as u64);
                    piece.t.extend_from_slice(&b.t);
                    piece.i.extend_from_slice(&b.i);
                    piece.j.extend_from_slice(&b.j);
                    piece.g.extend_from_slice(&b.g);
                    piece.eps.extend_from_slice(&b.eps);
                } else {
                    for k in 0..b.len() {
                        let t = b.t[k];
                        if t > t1 {
                            return Ok(Flow::Stop);
                        }
                        if t >= t0 {
                            piece.index.push(b.first_index + k as u64);
                            piece.t.push(t);
                            piece.i.push(b.i[k]);
                            piece.j.push(b.j[k]);
                            piece.g.push(b.g[k]);
                            piece.eps.push(b.eps[k]);
                        }
                    }
                }
                let full = piece.len() >= size;
                if full
                    && tx
                        .send(Ok(std::mem::replace(
                            &mut piece,
                            Columns::with_capacity(capacity),
                        )))
                        .is_err()
                {
                    return Ok(Flow::Stop); // Python let go of the iterator
                }
                Ok(Flow::Continue)
            });
            match result {
                Ok(_) if piece.len() > 0 => {
                    let _ = tx.send(Ok(piece));
                }
                Ok(_) => {}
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

#[pymodule]
fn _granlog(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(read_summary, m)?)?;
    m.add_function(wrap_pyfunction!(snapshot, m)?)?;
    m.add_function(wrap_pyfunction!(state_at, m)?)?;
    m.add_function(wrap_pyfunction!(stats, m)?)?;
    m.add_class::<CollisionPieces>()?;
    m.add("VERSION", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
