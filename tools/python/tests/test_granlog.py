"""Tests of the Python package `granlog` against the `granlog` command (run by .ci/run):

    python tools/python/tests/test_granlog.py GRANLOG_BINARY WORKDIR
"""

import json
import subprocess
import sys

import numpy as np
import pandas as pd

import granlog

g, work = sys.argv[1], sys.argv[2]


def run(*args):
    return subprocess.run([g, *args], check=True, capture_output=True, text=True).stdout


def bits(a):
    return np.asarray(a, dtype=np.float64).view(np.uint64)


log_path = f"{work}/py.mcap"
run("run", "--n", "3000", "--until-cpp", "40", "--snapshot-every-cpp", "10", "--out", log_path, "--force", "-q")
info = json.loads(run("info", log_path, "--json"))
log = granlog.open(log_path)

# What info says.
assert log.status["status"] == "complete" and log.status["complete"], log.status
assert log.config["n"] == 3000 and log.config == info["config"], log.config
assert log.derived["box_length"] == info["derived"]["box_length"]
assert log.n_collisions == info["collisions"] == 60000
assert len(log.energy) == info["samples"] and len(log.snapshots) == info["snapshots"] == 5
assert list(log.energy.columns[:6]) == ["t", "T", "kinetic", "collisions", "cpp", "dissipated"]
assert log.energy["t"].is_monotonic_increasing and log.energy["grid"].iloc[0] == "start"

# Collisions: all, a window, pieces; in run order, the window exactly the records in it.
c = log.collisions()
assert len(c["t"]) == 60000 and (np.diff(c["index"].astype(np.int64)) == 1).all()
assert c["i"].dtype == np.uint32 and (c["i"] < c["j"]).all()
w = log.collisions(t0=20.0, t1=30.0)
inside = (c["t"] >= 20.0) & (c["t"] <= 30.0)
assert np.array_equal(w["index"], c["index"][inside]) and np.array_equal(bits(w["g"]), bits(c["g"][inside]))
pieces = list(log.iter_collisions(piece=7000))
assert sum(len(p["t"]) for p in pieces) == 60000 and len(pieces) >= 5
assert len(log.collisions(t0=1e12)["t"]) == 0

# The exact state at a time, bit for bit what `granlog replay --at` writes.
run("replay", log_path, "--at", "25.5", "--out", f"{work}/py.csv", "--force")
ref = pd.read_csv(f"{work}/py.csv")
s = log.state_at(25.5)
for k in ("x", "y", "vx", "vy"):
    assert np.array_equal(bits(getattr(s, k)), bits(ref[k])), k
assert s.collisions == int((c["t"] <= 25.5).sum())

# Snapshots, lazily; the last one's temperature is the end message's.
last = log.snapshots[-1]
assert len(last) == 3000 and last.collisions == 60000
assert abs(last.temperature * log.config["mass"] - log.end["temperature"]) <= 1e-12 * log.end["temperature"]
assert log.snapshots[0].t == 0.0 and len(log.snapshots[1:3]) == 2

# The stats tables, as `granlog stats --json` gives them.
st = log.stats()
ref_stats = json.loads(run("stats", log_path, "--json"))
assert isinstance(st["collisions"], pd.DataFrame) and len(st["collisions"]) == len(ref_stats["collisions"])
assert st["collisions"]["frequency"].tolist() == [b["frequency"] for b in ref_stats["collisions"]]

# A resumed log starts at its run index; a cut one says so and gives what it holds.
more = f"{work}/py-more.mcap"
run("run", "--resume", log_path, "--until-cpp", "50", "--out", more, "--force", "-q")
m = granlog.open(more)
assert m.first_collision == 60000 and m.collisions()["index"][0] == 60000
data = open(log_path, "rb").read()
cut = f"{work}/py-cut.mcap"
open(cut, "wb").write(data[: len(data) // 2])
k = granlog.open(cut)
assert k.status["status"] == "not finalized" and not k.status["complete"], k.status
assert 0 < len(k.collisions()["t"]) < 60000

# The recording levels: a compact log gives the same records (t and g from its replay,
# eps derived in both); a log without collisions says so, and still has its samples.
assert log.recording == "full"
for level in ("compact", "off"):
    run("run", "--n", "3000", "--until-cpp", "40", "--snapshot-every-cpp", "10",
        "--record-collisions", level, "--out", f"{work}/py-{level}.mcap", "--force", "-q")
cl = granlog.open(f"{work}/py-compact.mcap")
assert cl.recording == "compact" and cl.status["complete"]
cc = cl.collisions()
for key in ("index", "i", "j"):
    assert np.array_equal(cc[key], c[key]), key
for key in ("t", "g", "eps"):
    assert np.array_equal(bits(cc[key]), bits(c[key])), key
wc = cl.collisions(t0=20.0, t1=30.0)
assert np.array_equal(wc["index"], w["index"]) and np.array_equal(bits(wc["t"]), bits(w["t"]))
off = granlog.open(f"{work}/py-off.mcap")
assert off.recording == "off" and off.status["complete"] and len(off.energy) == len(log.energy)
so = off.stats()
assert isinstance(so["collisions"], pd.DataFrame) and so["collisions"].empty and so["impact_speeds"] is None
try:
    off.collisions()
    raise AssertionError("collisions of a log without them")
except granlog.LogError as e:
    assert "records no collisions" in str(e), e

# The mcap package's own hook: with granlog's DecoderFactory, iter_decoded_messages()
# decodes every channel; the stored columns are what the package reads.
from mcap.reader import make_reader  # noqa: E402
from granlog.decoder import DecoderFactory  # noqa: E402

for path, ref, stored in [(log_path, c, ("t", "i", "j", "g")), (f"{work}/py-compact.mcap", cc, ("i", "j"))]:
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        seen = {}
        for _, channel, _, decoded in reader.iter_decoded_messages(log_time_order=False):
            seen.setdefault(channel.topic, []).append(decoded)
    batches = seen["/collisions"]
    assert all("eps" not in b.columns for b in batches)
    for key in stored:
        got = np.concatenate([b.columns[key] for b in batches])
        assert np.array_equal(got.view(np.uint8), np.asarray(ref[key]).view(np.uint8)), (path, key)
    assert [b.header["first_index"] for b in batches][0] == 0
    assert seen["/run"][0]["type"] == "start" and len(seen["/energy"]) == len(log.energy)
    assert sum(len(p) for p in seen["/snapshots"]) == 3000 * len(log.snapshots)

# Errors are granlog's one-line messages; a file that is no log raises granlog.LogError.
for bad, kind in [(f"{work}/none.mcap", OSError), (f"{work}/py.csv", granlog.LogError)]:
    try:
        granlog.open(bad)
        raise AssertionError(f"{bad} opened")
    except kind as e:
        assert "\n" not in str(e), e
try:
    log.state_at(1e9)
    raise AssertionError("a time past the end")
except ValueError as e:
    assert "past the end" in str(e), e

print("the granlog Python package: every check holds")
