"""Read granlog logs into numpy and pandas.

    import granlog
    log = granlog.open("granlog.mcap")
    log.config, log.derived, log.status      # dicts; status: complete / not finalized / damaged
    log.energy                               # pandas DataFrame, one row per energy sample
    c = log.collisions(t0=100.0, t1=200.0)   # dict of numpy arrays index, t, i, j, g, eps
    for piece in log.iter_collisions(): ...  # the same, piece by piece, bounded memory
    log.snapshots[2]                         # a snapshot: t, collisions, x, y, vx, vy, ...
    s = log.state_at(5000.0)                 # the exact state, bit for bit `granlog replay --at`
    log.stats()                              # the `granlog stats` tables as DataFrames

Everything is done by the granlog library (the Rust code of the `granlog` command):
reading and checking the log, decoding its binary columns, exact replay, statistics.
Errors are granlog's one-line messages, as granlog.LogError (a ValueError; OSError for
I/O).
"""

import json
import math
from collections.abc import Sequence
from os import PathLike
from typing import Dict, Iterator, Optional, Union

import numpy as np
import pandas as pd

from . import _granlog

__version__ = _granlog.VERSION
LogError = _granlog.LogError
__all__ = ["open", "Log", "State", "LogError"]

PathType = Union[str, PathLike]


def _time(t, name: str, default: Optional[float] = None) -> float:
    """A time argument: a number (NaN and text refused), or `default` for None."""
    if t is None and default is not None:
        return default
    if isinstance(t, (str, bytes)):
        raise TypeError(f"{name}: must be a number, got {t!r}")
    t = float(t)
    if math.isnan(t):
        raise ValueError(f"{name}: must be a number, got NaN")
    return t


def _numbers(values, name: str) -> list:
    """A list of numbers for `name` (a sequence; text, booleans and NaN refused)."""
    if isinstance(values, (str, bytes)):
        raise TypeError(f"{name}: must be a sequence of numbers, got {values!r}")
    out = []
    for v in values:
        if isinstance(v, (str, bytes, bool, np.bool_)):
            raise TypeError(f"{name}: must be numbers, got {v!r}")
        out.append(_time(v, name))
    return out


class State:
    """The state of all N disks at one time: `t`, `collisions` (before it), and numpy
    arrays `x`, `y` (at t, wrapped into [0, L)), `vx`, `vy`, the engine's reference
    columns `x_ref`, `y_ref`, `t_ref`, and `n_coll` (each disk's collisions so far)."""

    def __init__(self, d: dict, mass: float = 1.0):
        self.mass = float(mass)
        self.index = d["index"]
        self.t = d["t"]
        self.collisions = d["collisions"]
        for k in ("x", "y", "vx", "vy", "x_ref", "y_ref", "t_ref", "n_coll"):
            setattr(self, k, d[k])

    def __len__(self) -> int:
        return len(self.x)

    @property
    def temperature(self) -> float:
        """T = m Σ v² / (2N), m the config's mass (as `granlog replay --at` prints it)."""
        return float(self.mass * np.sum(self.vx * self.vx + self.vy * self.vy) / (2 * len(self)))

    def frame(self) -> pd.DataFrame:
        """The state as a DataFrame, one row per disk, its `id` first (as the CSV of
        `granlog replay --at T --out FILE.csv`)."""
        return pd.DataFrame(
            {"id": np.arange(len(self), dtype=np.uint32), "x": self.x, "y": self.y, "vx": self.vx, "vy": self.vy}
        )

    def __repr__(self) -> str:
        return f"State(t={self.t!r}, collisions={self.collisions}, N={len(self)})"


class _Snapshots(Sequence):
    """The log's snapshots, read one at a time when asked for."""

    def __init__(self, path: str, heads: dict, mass: float = 1.0):
        self._path = path
        self._mass = mass
        self.index = heads["index"]
        self.t = heads["t"]
        self.collisions = heads["collisions"]

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, k):
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(len(self)))]
        asked = k
        if k < 0:
            k += len(self)
        if not 0 <= k < len(self):
            raise IndexError(f"snapshot {asked} of {len(self)}")
        return State(_granlog.snapshot(self._path, int(self.index[k])), self._mass)

    def __repr__(self) -> str:
        return f"<{len(self)} snapshots at t = {self.t.tolist()}>"


class Log:
    """A granlog log, read once through on opening (the start and end messages, every
    energy sample, where the snapshots are); collisions, snapshots and states are read
    when asked for."""

    def __init__(self, path: PathType):
        self.path = str(path)
        s = _granlog.read_summary(self.path)
        start = json.loads(s["start"]) if s["start"] else {}
        self.start = start
        self.end: Optional[dict] = json.loads(s["end"]) if s["end"] else None
        self.config: dict = start.get("config", {})
        self.derived: dict = start.get("derived", {})
        self.format_version = start.get("format_version")
        self.first_collision: int = s["first_collision"]
        self.n_collisions: int = s["collisions"]
        self.damage: Optional[str] = s["damage"]
        if s["complete"]:
            status = "complete"
        elif s["damage"] and s["finalized"]:
            status = "damaged"
        elif s["damage"] or not s["finalized"]:
            status = "not finalized"
        else:
            status = "unfinished"
        self.status = {
            "status": status,
            "complete": s["complete"],
            "finalized": s["finalized"],
            "damage": s["damage"],
            "stop_reason": self.end.get("stop_reason") if self.end else None,
        }
        e = s["energy"]
        self.energy = pd.DataFrame(
            {
                "t": e["t"],
                "T": e["T"],
                "kinetic": e["kinetic"],
                "collisions": e["collisions"],
                "cpp": e["cpp"],
                "dissipated": e["dissipated"],
                "px": e["px"],
                "py": e["py"],
                "events": e["events"].astype(np.int64),
                "grid": e["grid"],
            }
        )
        self.snapshots = _Snapshots(self.path, s["snapshots"], self.config.get("mass", 1.0))
        # What the log records of each collision: "full" (t, i, j, g), "compact" (i, j;
        # t and g rebuilt by a replay of the log, which reading them does), "off" (none).
        self.recording: str = self.config.get("record", {}).get("collisions", "full")

    def iter_collisions(
        self, t0: float = -np.inf, t1: float = np.inf, piece: int = 1 << 16, threads: int = 0
    ) -> Iterator[Dict[str, np.ndarray]]:
        """The collision records with t0 <= t <= t1 in run order, as dicts of numpy arrays
        (`index` the run index, `t`, `i`, `j`, `g`, `eps`) of about `piece` records each,
        read ahead at most two pieces. A finalized log is read through its chunk index:
        the window's first chunk is found without reading what comes before, and the
        chunks are decoded on `threads` threads (0: one per core). ε is derived from g
        and the law (not stored from format 4 on); a compact log's t and g come from a
        replay of it, from the last snapshot before t0."""
        if self.recording == "off":
            raise LogError(
                f"{self.path}: this log records no collisions (record.collisions = off): "
                "only its energy samples and snapshots can be read"
            )
        if int(piece) < 1 or int(threads) < 0:
            raise ValueError(f"piece must be >= 1 and threads >= 0, got {piece} and {threads}")
        t0, t1 = _time(t0, "t0", -np.inf), _time(t1, "t1", np.inf)
        return iter(_granlog.CollisionPieces(self.path, t0, t1, int(piece), int(threads)))

    def collisions(self, t0: Optional[float] = -np.inf, t1: Optional[float] = np.inf) -> Dict[str, np.ndarray]:
        """The collision records with t0 <= t <= t1, all in one dict of numpy arrays."""
        pieces = list(self.iter_collisions(t0, t1))
        names = ("index", "t", "i", "j", "g", "eps")
        if not pieces:
            dtypes = (np.uint64, np.float64, np.uint32, np.uint32, np.float64, np.float64)
            return {k: np.empty(0, dtype=d) for k, d in zip(names, dtypes)}
        return {k: np.concatenate([p[k] for p in pieces]) for k in names}

    def state_at(self, t: float) -> State:
        """The exact state at time t: the last snapshot before t, then every record up to
        t, applied with the engine's own collision function (`granlog replay --at`)."""
        if isinstance(t, (str, bytes)):
            raise TypeError(f"t: must be a number, got {t!r}")
        t = float(t)
        if not (math.isfinite(t) and t >= 0):
            raise ValueError(f"t: must be a finite time >= 0, got {t}")
        return State(_granlog.state_at(self.path, t), self.config.get("mass", 1.0))

    def stats(self, bins_per_decade: int = 5, marks_cpp=(), times=()) -> Dict[str, object]:
        """`granlog stats` as DataFrames: `temperature` (T(t) against theory),
        `collisions` (per time bin), `snapshots` (one row per snapshot, a column per
        measure: `velocity.a2`, `velocity.tail_c2`, `clustering.largest_cluster`,
        `clustering.density_variance`, ...), and the rest (theory constants) as they
        are. `marks_cpp` (collisions per particle 2C/N) keeps only the snapshot nearest
        each, as `granlog stats --marks`; marks that no snapshot answers raise LogError
        (unless `times` are given). `times` adds a row for the exact state at each
        simulated time, rebuilt from the log, as `granlog stats --times` (its `index`
        is NaN: not a recorded snapshot)."""
        if isinstance(bins_per_decade, bool) or not isinstance(bins_per_decade, (int, np.integer)):
            raise TypeError(f"bins_per_decade: must be a whole number, got {bins_per_decade!r}")
        if not 1 <= bins_per_decade <= 1000:
            raise ValueError(f"bins_per_decade: must lie in [1, 1000], got {bins_per_decade}")
        s = json.loads(
            _granlog.stats(
                self.path,
                int(bins_per_decade),
                _numbers(marks_cpp, "marks_cpp"),
                _numbers(times, "times"),
            )
        )
        out: Dict[str, object] = {}
        # The tables as DataFrames, empty ones too (a log without collision records has
        # no collision bins; its impact_speeds is None).
        tables = ("temperature", "collisions", "snapshots")
        for k, v in s.items():
            if k == "snapshots":
                # One column per measure: velocity.a2, clustering.largest_cluster, ...
                out[k] = pd.json_normalize(v) if v else pd.DataFrame(v)
            elif k in tables or (isinstance(v, list) and v and isinstance(v[0], dict)):
                out[k] = pd.DataFrame(v)
            else:
                out[k] = v
        return out

    def __repr__(self) -> str:
        c = self.config
        return (
            f"<granlog log {self.path}: N = {c.get('n')}, eta = {c.get('eta')}, "
            f"{self.n_collisions} collision records, {len(self.energy)} energy samples, "
            f"{len(self.snapshots)} snapshots, {self.status['status']}>"
        )


def open(path: PathType) -> Log:  # noqa: A001 (the name users expect)
    """Opens a granlog log."""
    return Log(path)
