#!/usr/bin/env python3
"""Read a granlog log with nothing but the `mcap` package and numpy.

    pip install mcap zstandard numpy
    python3 tools/python/read_log.py granlog.mcap

The binary channels are decoded from the layout documents embedded in the file as their
schemas (see schemas/), so this reader follows the format without hard-coding it. It
checks the log's own bookkeeping as it goes and exits 1 if anything is inconsistent.
A log that is not complete (a killed run, a cut or damaged file) is read up to where it
ends or its damage starts (chunk CRCs are checked), and said to be so; a resumed log's
records start at the run index where it took over.
"""
import json
import sys

import numpy as np
from mcap.reader import NonSeekingReader


def decode_columns(layout, data):
    """Decode a granlog.columns message: header fields, then one numpy array per column."""
    header, offset = {}, 0
    for field in layout["header"]:
        dtype = np.dtype(field["dtype"])
        header[field["name"]] = np.frombuffer(data, dtype, 1, offset)[0].item()
        offset += dtype.itemsize
    count = header["count"]
    columns = {}
    # Layout 3 of /collisions: the columns depend on the header's kind.
    cols = layout["columns_by_kind"][str(header["kind"])] if "columns_by_kind" in layout \
        else layout["columns"]
    for col in cols:
        dtype = np.dtype(col["dtype"])
        size = dtype.itemsize
        if col.get("shuffle"):
            planes = np.frombuffer(data, np.uint8, count * size, offset)
            values = planes.reshape(size, count).T.copy().view(dtype).reshape(count)
        else:
            values = np.frombuffer(data, dtype, count, offset)
        if col.get("delta") == "bits":
            bits = values.view(np.dtype(col["stored_dtype"]))
            values = np.cumsum(bits, dtype=np.uint64).view(dtype)
        columns[col["name"]] = values
        offset += count * size
    if offset != len(data):
        raise ValueError(f"{layout['name']}: {len(data)} bytes, layout says {offset}")
    return header, columns


def restitution(law, t, i, j, g, last):
    """The eps each record got, from g and the law (docs/format.md, "Collision records");
    `last` holds every disk's previous collision time (NaN: none), for the TC model."""
    kind = law["law"]
    if kind == "elastic":
        eps = np.ones_like(g)
    elif kind == "constant":
        eps = np.full_like(g, law["eps"])
    elif kind == "step":
        eps = np.where(g > law["g_star"], law["eps_star"], 1.0)
    else:  # viscoelastic, the series held beyond x = 0.25 (the same to rounding, not to the bit)
        x = np.minimum((law["beta"] * g) ** 0.2, 0.25)
        eps = 1.0 - 1.15344 * x + 0.79826 * x * x
    tc = law.get("tc")
    if tc is not None:
        for k in range(len(t)):
            a, b = last[i[k]], last[j[k]]
            if (not np.isnan(a) and t[k] - a < tc) or (not np.isnan(b) and t[k] - b < tc):
                eps[k] = 1.0
            last[i[k]] = last[j[k]] = t[k]
    return eps


def read(path):
    """Every message of the log in file order, up to its end or its damage: the
    messages, and None or a description of where reading stopped."""
    messages, damage = [], None
    with open(path, "rb") as f:
        try:
            for schema, channel, message in NonSeekingReader(f, validate_crcs=True).iter_messages(log_time_order=False):
                messages.append((schema, channel, message))
        except Exception as e:  # a cut file, a failed CRC, a bad length: damage
            damage = f"{type(e).__name__}: {e}" if str(e) else \
                f"{type(e).__name__}: the file ends before its footer"
    return messages, damage


def main(path):
    collisions, batches, energy, snapshots, run = 0, 0, [], [], {}
    piece = None
    losses = 0.0
    first = None
    last_collision = None
    compact = False
    messages, damage = read(path)
    for schema, channel, message in messages:
            if channel.topic == "/run":
                m = json.loads(message.data)
                run[m["type"]] = m
            elif channel.topic == "/energy":
                energy.append(json.loads(message.data))
            elif channel.topic == "/collisions":
                head, c = decode_columns(json.loads(schema.data), message.data)
                if first is None:
                    # A resumed log's records continue the run's numbering.
                    resumed = run.get("start", {}).get("derived", {}).get("resumed_from")
                    first = resumed["collisions"] if resumed else 0
                assert head["first_index"] == first + collisions, "collision batches not contiguous"
                collisions += head["count"]
                batches += 1
                if "eps" not in c and "g" in c:  # format 4: eps derived from g and the law
                    if last_collision is None:
                        snap0 = snapshots[0][2] if snapshots else None
                        last_collision = np.where(snap0["n_coll"] > 0, snap0["t_ref"], np.nan) \
                            if snap0 is not None else np.full(run["start"]["config"]["n"], np.nan)
                    c["eps"] = restitution(run["start"]["config"]["restitution"], c["t"],
                                           c["i"], c["j"], c["g"], last_collision)
                if "g" in c:
                    losses += float(np.sum(0.25 * (1 - c["eps"] ** 2) * c["g"] ** 2))
                else:
                    compact = True  # t and g only from a replay of the log
            elif channel.topic == "/snapshots":
                head, c = decode_columns(json.loads(schema.data), message.data)
                # Layout 3 writes a snapshot in pieces of consecutive disks, in order.
                start, total = head.get("first", 0), head.get("total", head["count"])
                if start == 0:
                    piece = (head["time"], head["collisions"], head["index"], [c])
                else:
                    assert piece is not None \
                        and piece[:3] == (head["time"], head["collisions"], head["index"]) \
                        and sum(len(p["vx"]) for p in piece[3]) == start, "snapshot pieces out of order"
                    piece[3].append(c)
                if start + head["count"] == total:
                    cols = {k: np.concatenate([p[k] for p in piece[3]]) for k in c}
                    snapshots.append((head["time"], head["collisions"], cols))
    first = first or 0
    config = run["start"]["config"]
    config.setdefault("record", {})
    n, mass = config["n"], config["mass"]
    print(f"{path}: N = {n}, law = {config['restitution']}")
    span = f"run indices {first}..{first + collisions}, " if first else ""
    print(f"  {collisions} collisions in {batches} batches "
          f"({span}{2 * (first + collisions) / n:.2f} collisions per particle, 2C/N)")
    print(f"  {len(energy)} energy samples, last: t = {energy[-1]['t']:.4g}, "
          f"T = {energy[-1]['temperature']:.6g}")
    t, c, cols = snapshots[-1]
    temperature = mass * float(np.sum(cols["vx"] ** 2 + cols["vy"] ** 2)) / (2 * n)
    print(f"  {len(snapshots)} snapshots, last at t = {t:.4g} after {c} collisions, T = {temperature:.6g}")

    problems = []
    end = run.get("end")
    if damage is not None:
        print(f"  NOT COMPLETE: read up to the damage; {damage}")
    elif end is None:
        print("  NOT COMPLETE: no /run end message (the run did not finish)")
    elif config["record"].get("collisions") == "off":
        print("  no collision records (record.collisions = off): samples and snapshots only")
    elif end["collisions"] != first + collisions:
        problems.append(f"end message says {end['collisions']} collisions, "
                        f"log holds {first + collisions}")
    # The losses of all the records read are the energy drop between the first sample
    # and one taken after the last of them (a cut log's last records may postdate it).
    if compact:
        print("  compact records (record.collisions = compact): their t and g come from a "
              "replay (granlog replay, or the granlog package); energy check skipped")
    elif energy[-1]["collisions"] == first + collisions and energy[0]["collisions"] == first:
        drop = energy[0]["kinetic_energy"] - energy[-1]["kinetic_energy"]
        if abs(drop - mass * losses) > 1e-9 * max(abs(drop), 1.0):
            problems.append(f"energy drop {drop} but the collision records lose {mass * losses}")
    if c == energy[-1]["collisions"] and \
            abs(temperature - energy[-1]["temperature"]) > 1e-12 * max(temperature, 1e-300):
        problems.append("last snapshot and last energy sample disagree on T")
    for p in problems:
        print("inconsistent:", p)
    return 1 if problems else 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: read_log.py LOG.mcap")
    sys.exit(main(sys.argv[1]))
