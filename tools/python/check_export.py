#!/usr/bin/env python3
"""Checks granlog's exports with the tools they are for.

    python tools/python/check_export.py xyz FILE.xyz STATE.csv
        ASE reads every frame of the extended XYZ file: the periodic cell, and ids,
        positions and velocities bit for bit against the CSV of the same state (the
        first frame), which pandas reads without options.
    python tools/python/check_export.py foxglove FILE.mcap SCHEMA_DIR
        every message of the companion file validates against Foxglove's published JSON
        schema of its name (SCHEMA_DIR/NAME.json, e.g. SceneUpdate.json for
        foxglove.SceneUpdate) or, for granlog's own channels, the schema embedded in the
        file; log_time never decreases.

Exits 1 on the first failure, with what failed.
"""

import json
import sys


def check_xyz(xyz_path: str, csv_path: str) -> None:
    import ase.io
    import numpy as np
    import pandas

    frames = ase.io.read(xyz_path, index=":", format="extxyz")
    table = pandas.read_csv(csv_path)
    assert list(table.columns) == ["id", "x", "y", "vx", "vy"], list(table.columns)
    first = frames[0]
    assert len(first) == len(table), (len(first), len(table))
    assert list(first.pbc) == [True, True, False], first.pbc
    cell = first.cell.array
    assert cell[0, 0] == cell[1, 1] > 0 and cell[0, 1] == cell[1, 0] == 0, cell
    ids = first.arrays["id"]
    assert (ids == table["id"].to_numpy()).all()
    pos = first.get_positions()
    velo = first.arrays["velo"]
    for name, got, want in [
        ("x", pos[:, 0], table["x"]),
        ("y", pos[:, 1], table["y"]),
        ("vx", velo[:, 0], table["vx"]),
        ("vy", velo[:, 1], table["vy"]),
    ]:
        want = want.to_numpy(dtype=np.float64)
        same = got.view(np.uint64) == want.view(np.uint64)
        assert same.all(), f"{name}: {np.count_nonzero(~same)} values differ in their bits"
    assert np.all(first.arrays["radius"] > 0)
    for f in frames:
        assert "Time" in f.info and "collisions" in f.info, f.info
    print(f"{xyz_path}: ASE read {len(frames)} frames of {len(first)} disks; "
          f"the first is {csv_path} bit for bit: ok")


def check_foxglove(path: str, schema_dir: str) -> None:
    import jsonschema
    from mcap.reader import make_reader

    validators = {}
    counts = {}
    last = 0
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            assert message.log_time >= last, f"{channel.topic}: log_time goes back"
            last = message.log_time
            name = schema.name
            if name not in validators:
                if name.startswith("foxglove."):
                    text = json.load(open(f"{schema_dir}/{name.split('.', 1)[1]}.json"))
                else:
                    text = json.loads(schema.data)
                jsonschema.Draft202012Validator.check_schema(text)
                validators[name] = jsonschema.Draft202012Validator(text)
            value = json.loads(message.data)
            errors = list(validators[name].iter_errors(value))
            assert not errors, f"{channel.topic} ({name}): {errors[0].message}"
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    for topic in ["/disks", "/energy", "/collisions", "/log"]:
        assert counts.get(topic, 0) > 0, f"no {topic} messages"
    summary = ", ".join(f"{t} {n}" for t, n in sorted(counts.items()))
    print(f"{path}: {summary}, every message valid against Foxglove's schemas: ok")


def main() -> int:
    try:
        if sys.argv[1] == "xyz":
            check_xyz(sys.argv[2], sys.argv[3])
        elif sys.argv[1] == "foxglove":
            check_foxglove(sys.argv[2], sys.argv[3])
        else:
            raise SystemExit(f"unknown check {sys.argv[1]}")
    except AssertionError as e:
        print(f"FAILED: {e}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
