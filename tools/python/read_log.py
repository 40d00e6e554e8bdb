#!/usr/bin/env python3
"""Read a granlog log with nothing but the `mcap` package and numpy.

    pip install mcap zstandard numpy
    python3 tools/python/read_log.py granlog.mcap

The binary channels are decoded from the layout documents embedded in the file as their
schemas (see schemas/), so this reader follows the format without hard-coding it. It
checks the log's own bookkeeping as it goes and exits 1 if anything is inconsistent.
"""
import json
import sys

import numpy as np
from mcap.reader import make_reader


def decode_columns(layout, data):
    """Decode a granlog.columns message: header fields, then one numpy array per column."""
    header, offset = {}, 0
    for field in layout["header"]:
        dtype = np.dtype(field["dtype"])
        header[field["name"]] = np.frombuffer(data, dtype, 1, offset)[0].item()
        offset += dtype.itemsize
    count = header["count"]
    columns = {}
    for col in layout["columns"]:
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


def main(path):
    collisions, batches, energy, snapshots, run = 0, 0, [], [], {}
    piece = None
    losses = 0.0
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if channel.topic == "/run":
                m = json.loads(message.data)
                run[m["type"]] = m
            elif channel.topic == "/energy":
                energy.append(json.loads(message.data))
            elif channel.topic == "/collisions":
                head, c = decode_columns(json.loads(schema.data), message.data)
                assert head["first_index"] == collisions, "collision batches not contiguous"
                collisions += head["count"]
                batches += 1
                losses += float(np.sum(0.25 * (1 - c["eps"] ** 2) * c["g"] ** 2))
            elif channel.topic == "/snapshots":
                head, c = decode_columns(json.loads(schema.data), message.data)
                # Layout 3 writes a snapshot in pieces of consecutive disks, in order.
                first, total = head.get("first", 0), head.get("total", head["count"])
                if first == 0:
                    piece = (head["time"], head["collisions"], head["index"], [c])
                else:
                    assert piece is not None \
                        and piece[:3] == (head["time"], head["collisions"], head["index"]) \
                        and sum(len(p["vx"]) for p in piece[3]) == first, "snapshot pieces out of order"
                    piece[3].append(c)
                if first + head["count"] == total:
                    cols = {k: np.concatenate([p[k] for p in piece[3]]) for k in c}
                    snapshots.append((head["time"], head["collisions"], cols))

    config = run["start"]["config"]
    n, mass = config["n"], config["mass"]
    print(f"{path}: N = {n}, law = {config['restitution']}")
    print(f"  {collisions} collisions in {batches} batches "
          f"({2 * collisions / n:.2f} collisions per particle, 2C/N)")
    print(f"  {len(energy)} energy samples, last: t = {energy[-1]['t']:.4g}, "
          f"T = {energy[-1]['temperature']:.6g}")
    t, c, cols = snapshots[-1]
    temperature = mass * float(np.sum(cols["vx"] ** 2 + cols["vy"] ** 2)) / (2 * n)
    print(f"  {len(snapshots)} snapshots, last at t = {t:.4g} after {c} collisions, T = {temperature:.6g}")

    problems = []
    end = run.get("end")
    if end is None:
        problems.append("no /run end message: the run did not finish")
    elif end["collisions"] != collisions:
        problems.append(f"end message says {end['collisions']} collisions, log holds {collisions}")
    drop = energy[0]["kinetic_energy"] - energy[-1]["kinetic_energy"]
    if abs(drop - mass * losses) > 1e-9 * max(abs(drop), 1.0):
        problems.append(f"energy drop {drop} but the collision records lose {mass * losses}")
    if abs(temperature - energy[-1]["temperature"]) > 1e-12 * max(temperature, 1e-300):
        problems.append("last snapshot and last energy sample disagree on T")
    for p in problems:
        print("inconsistent:", p)
    return 1 if problems else 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: read_log.py LOG.mcap")
    sys.exit(main(sys.argv[1]))
