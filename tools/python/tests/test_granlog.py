"""The Python package `granlog` against the `granlog` command, on the same logs (run by
.ci/run from a fresh virtual environment):

    GRANLOG_BIN=target/release/granlog python -m pytest tools/python/tests
"""
import json

import numpy as np
import pandas as pd
import pytest
from mcap.reader import make_reader

import granlog
from conftest import CPP, N, bits
from granlog.decoder import DecoderFactory


def chunk_end_times(path):
    """The end times of the log's chunks, from its MCAP chunk index (log_time = the bits of t)."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    ends = np.array([c.message_end_time for c in summary.chunk_indexes], dtype=np.uint64)
    return ends.view(np.float64)


def test_what_info_says(cli, full):
    info = cli.json("info", full, "--json")
    log = granlog.open(full)
    assert log.status["status"] == "complete" and log.status["complete"], log.status
    assert log.config["n"] == N and log.config == info["config"]
    assert log.derived["box_length"] == info["derived"]["box_length"]
    assert log.n_collisions == info["collisions"] == N * CPP // 2
    assert len(log.energy) == info["samples"] and len(log.snapshots) == info["snapshots"] == 5
    assert list(log.energy.columns[:6]) == ["t", "T", "kinetic", "collisions", "cpp", "dissipated"]
    assert log.energy["t"].is_monotonic_increasing and log.energy["grid"].iloc[0] == "start"
    assert log.recording == "full" and "complete" in repr(log)


def test_collisions_in_run_order_and_their_sums(full, all_records):
    log, c = granlog.open(full), all_records
    assert len(c["t"]) == log.n_collisions and (np.diff(c["index"].astype(np.int64)) == 1).all()
    assert c["i"].dtype == np.uint32 and (c["i"] < c["j"]).all() and (np.diff(c["t"]) >= 0).all()
    # The energy the records dissipate, (1 - eps^2) m g^2 / 4 each, is the end message's.
    m = log.config["mass"]
    lost = np.sum((1 - c["eps"] ** 2) * m * c["g"] ** 2 / 4)
    assert abs(lost - log.end["dissipated"]) <= 1e-9 * log.end["dissipated"]
    # And the collision counts per sample are the energy samples'.
    counts = np.searchsorted(c["t"], log.energy["t"].to_numpy(), side="right")
    assert (counts == log.energy["collisions"].to_numpy()).all()


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_windows_at_chunk_edges(full, all_records, threads):
    log, c = granlog.open(full), all_records
    ends = chunk_end_times(full)
    assert len(ends) > 6
    for t0, t1 in [(ends[3], ends[5]), (ends[4], ends[4]), (ends[-2], np.inf),
                   (-np.inf, ends[2]), (c["t"][1000], c["t"][1000]), (20.0, 30.0)]:
        w = {k: np.concatenate([p[k] for p in log.iter_collisions(t0, t1, threads=threads)] or
                               [np.empty(0, dtype=c[k].dtype)]) for k in c}
        inside = (c["t"] >= t0) & (c["t"] <= t1)
        assert inside.sum() > 0 or t0 == t1
        for k in c:
            assert np.array_equal(w[k].view(np.uint8), c[k][inside].view(np.uint8)), (t0, t1, k)
    assert len(log.collisions(t0=1e12)["t"]) == 0


def test_pieces_bounded(full):
    log = granlog.open(full)
    pieces = list(log.iter_collisions(piece=7000))
    assert sum(len(p["t"]) for p in pieces) == log.n_collisions
    assert len(pieces) >= 5 and max(len(p["t"]) for p in pieces) <= 7000


def test_state_at_is_replay_at(cli, full, all_records):
    csv = str(cli.work / "at.csv")
    cli("replay", full, "--at", "25.5", "--out", csv, "--force")
    ref = pd.read_csv(csv)
    s = granlog.open(full).state_at(25.5)
    for k in ("x", "y", "vx", "vy"):
        assert np.array_equal(bits(getattr(s, k)), bits(ref[k])), k
    assert s.collisions == int((all_records["t"] <= 25.5).sum())
    with pytest.raises(ValueError, match="past the end"):
        granlog.open(full).state_at(1e9)
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="finite time"):
            granlog.open(full).state_at(bad)


def test_snapshots(full):
    log = granlog.open(full)
    last = log.snapshots[-1]
    assert len(last) == N and last.collisions == log.n_collisions
    assert abs(last.temperature - log.end["temperature"]) <= 1e-12 * log.end["temperature"]
    assert log.snapshots[0].t == 0.0 and len(log.snapshots[1:3]) == 2
    assert isinstance(last.frame(), pd.DataFrame) and len(last.frame()) == N


def test_stats_tables_are_the_command_s(cli, full):
    st = granlog.open(full).stats()
    ref = cli.json("stats", full, "--json")
    for table in ("temperature", "collisions", "snapshots"):
        got = st[table]
        assert isinstance(got, pd.DataFrame) and len(got) == len(ref[table]), table
        expected = pd.json_normalize(ref[table]) if table == "snapshots" else pd.DataFrame(ref[table])
        pd.testing.assert_frame_equal(got, expected, check_exact=True, obj=table)
    assert "velocity.a2" in st["snapshots"].columns and "clustering.largest_cluster" in st["snapshots"].columns


def test_resumed_log_starts_at_its_run_index(cli, full):
    more = str(cli.work / "more.mcap")
    cli("run", "--resume", full, "--until-cpp", str(CPP + 10), "--out", more, "--force", "-q")
    m = granlog.open(more)
    assert m.status["complete"] and m.first_collision == N * CPP // 2
    c = m.collisions()
    assert c["index"][0] == m.first_collision and len(c["t"]) == m.n_collisions - 0


def test_cut_and_damaged_logs_give_what_they_hold(cli, full):
    data = open(full, "rb").read()
    cut = cli.work / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    k = granlog.open(str(cut))
    assert k.status["status"] == "not finalized" and not k.status["complete"], k.status
    assert 0 < len(k.collisions()["t"]) < N * CPP // 2
    # A flipped byte inside a chunk in the middle: the chunk is not used, the records
    # before it are read (through the index and in a pass alike), the status says so.
    with open(full, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    c = chunks[len(chunks) // 2]
    flipped = bytearray(data)
    flipped[c.chunk_start_offset + c.chunk_length // 2] ^= 0x10
    bad = cli.work / "flipped.mcap"
    bad.write_bytes(bytes(flipped))
    d = granlog.open(str(bad))
    # As `granlog info` says: read up to the damage, not finalized (the pass ends there).
    assert not d.status["complete"] and "CRC does not match" in d.status["damage"], d.status
    got = d.collisions()["t"]
    whole = granlog.open(full).collisions()["t"]
    assert 0 < len(got) < len(whole) and np.array_equal(bits(got), bits(whole[: len(got)]))


def test_levels(compact, off, full, all_records):
    c = all_records
    cl = granlog.open(compact)
    assert cl.recording == "compact" and cl.status["complete"]
    cc = cl.collisions()
    for key in ("index", "i", "j"):
        assert np.array_equal(cc[key], c[key]), key
    for key in ("t", "g", "eps"):
        assert np.array_equal(bits(cc[key]), bits(c[key])), key
    ends = chunk_end_times(compact)
    for t0, t1 in [(20.0, 30.0), (ends[-3], ends[-2])]:
        wc = cl.collisions(t0=t0, t1=t1)
        inside = (c["t"] >= t0) & (c["t"] <= t1)
        assert np.array_equal(wc["index"], c["index"][inside]) and np.array_equal(bits(wc["t"]), bits(c["t"][inside]))
    o = granlog.open(off)
    assert o.recording == "off" and o.status["complete"] and len(o.energy) == len(granlog.open(full).energy)
    so = o.stats()
    assert isinstance(so["collisions"], pd.DataFrame) and so["collisions"].empty and so["impact_speeds"] is None
    with pytest.raises(granlog.LogError, match="records no collisions"):
        o.collisions()


@pytest.mark.parametrize("level", ["full", "compact"])
def test_decoder_factory(request, level, all_records):
    """The mcap package's own hook: with granlog's DecoderFactory, iter_decoded_messages()
    decodes every channel; the stored columns are what granlog reads."""
    path = request.getfixturevalue(level)
    stored = ("t", "i", "j", "g") if level == "full" else ("i", "j")
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        seen = {}
        for _, channel, _, decoded in reader.iter_decoded_messages(log_time_order=False):
            seen.setdefault(channel.topic, []).append(decoded)
    batches = seen["/collisions"]
    assert all("eps" not in b.columns for b in batches)
    for key in stored:
        got = np.concatenate([b.columns[key] for b in batches])
        assert np.array_equal(got.view(np.uint8), np.asarray(all_records[key]).view(np.uint8)), key
    assert batches[0].header["first_index"] == 0
    assert seen["/run"][0]["type"] == "start" and len(seen["/energy"]) == len(granlog.open(path).energy)
    assert sum(len(p) for p in seen["/snapshots"]) == N * len(granlog.open(path).snapshots)


def test_arguments_are_checked_as_the_command_checks_them(cli, full):
    log = granlog.open(full)
    with pytest.raises(ValueError, match="NaN"):
        log.collisions(float("nan"), 1.0)
    assert len(log.collisions(None, None)["t"]) == log.n_collisions
    with pytest.raises(ValueError, match="bins_per_decade"):
        log.stats(bins_per_decade=0)
    with pytest.raises(granlog.LogError, match="no snapshot near"):
        log.stats(marks_cpp=(500,))
    assert len(log.stats(marks_cpp=(20,))["snapshots"]) == 1
    with pytest.raises(ValueError, match="^times: must be finite times >= 0, got -1"):
        log.stats(times=(-1.0,))
    with pytest.raises(ValueError, match="^marks_cpp: must be finite numbers >= 0"):
        log.stats(marks_cpp=(-50,))
    for bad in ("100", ["100"], [True]):
        with pytest.raises(TypeError, match="times"):
            log.stats(times=bad)
    with pytest.raises(TypeError, match="marks_cpp"):
        log.stats(marks_cpp=["50"])
    with pytest.raises(ValueError, match="bins_per_decade"):
        log.stats(bins_per_decade=-1)
    with pytest.raises(TypeError, match="bins_per_decade"):
        log.stats(bins_per_decade=2.5)
    with pytest.raises(TypeError, match="number"):
        log.state_at("5")
    with pytest.raises(IndexError, match="snapshot -6 of 5"):
        log.snapshots[-6]


def test_stats_at_times_are_the_command_s(cli, full):
    log = granlog.open(full)
    t = 0.5 * (log.snapshots[1].t + log.snapshots[2].t)
    st = log.stats(times=(t,))
    ref = cli.json("stats", full, "--json", "--times", repr(t))
    pd.testing.assert_frame_equal(st["snapshots"], pd.json_normalize(ref["snapshots"]), check_exact=True)
    # The rebuilt state is listed with the snapshots, in time order, without an index.
    snaps = st["snapshots"]
    assert len(snaps) == len(log.snapshots) + 1 and snaps["t"].is_monotonic_increasing
    assert snaps["index"].isna().sum() == 1 and snaps.loc[snaps["index"].isna(), "t"].item() == t
    # With marks: the marked snapshot and the state; marks no snapshot answers are then
    # not an error, as with the command.
    assert len(log.stats(marks_cpp=(20,), times=(t,))["snapshots"]) == 2
    assert len(log.stats(marks_cpp=(500,), times=(t,))["snapshots"]) == 1


def test_temperature_uses_the_mass(cli):
    heavy = str(cli.work / "heavy.mcap")
    (cli.work / "heavy.json").write_text('{"n": 500, "mass": 2.0, "stop": {"until_cpp": 20}}')
    cli("run", "--config", str(cli.work / "heavy.json"), "--out", heavy, "--force", "-q")
    log = granlog.open(heavy)
    s = log.state_at(5.0)
    printed = cli("replay", heavy, "--at", "5")
    printed_t = float(printed.split("T = ")[1].split()[0])
    assert abs(printed_t - s.temperature) <= 1e-9 * s.temperature, printed
    assert abs(log.snapshots[-1].temperature - log.end["temperature"]) <= 1e-12 * log.end["temperature"]
    assert list(s.frame().columns) == ["id", "x", "y", "vx", "vy"]


def test_errors_are_one_line(cli, full):
    foreign = cli.work / "foreign.mcap"
    foreign.write_text("x,y\n1,2\n")
    for bad, kind in [(str(cli.work / "none.mcap"), OSError), (str(foreign), granlog.LogError)]:
        with pytest.raises(kind) as e:
            granlog.open(bad)
        assert "\n" not in str(e.value), e.value
    other = cli.work / "other.mcap"
    other.write_bytes(b"\x89MCAP0\r\n" + b"\0" * 100)
    with pytest.raises(granlog.LogError):
        granlog.open(str(other))
    assert json.loads(json.dumps(granlog.open(full).status))["complete"]
