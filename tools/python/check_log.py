#!/usr/bin/env python3
"""Checks a granlog log with generic tools only (the `mcap` and `jsonschema` packages).

- Every JSON message (encoding `json`) validates against the JSON Schema embedded in the
  same file for its channel.
- `log_time` never decreases in file order, over all channels together (what an MCAP
  doctor asks of a file).
- Format 4 on: `log_time` is the bit pattern of the simulated time, so the time a JSON
  message states (`t` of a sample or an end message) is `log_time` read as a double.

    python tools/python/check_log.py LOG [LOG ...]

Prints one line per log; exits 1 if any check fails.
"""

import json
import struct
import sys

import jsonschema
from mcap.reader import make_reader


def as_time(log_time: int) -> float:
    return struct.unpack("<d", struct.pack("<Q", log_time))[0]


def check(path: str) -> list:
    problems = []
    validators = {}
    last = None
    counts = {}
    fmt = None
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            topic = channel.topic
            counts[topic] = counts.get(topic, 0) + 1
            if last is not None and message.log_time < last[0]:
                problems.append(
                    f"{topic} message {counts[topic]} goes back in time "
                    f"(log_time {message.log_time} after {last[0]} of {last[1]})"
                )
            last = (message.log_time, topic)
            if channel.message_encoding != "json":
                continue
            if schema is None or schema.encoding != "jsonschema":
                problems.append(f"{topic}: JSON channel without a jsonschema schema")
                continue
            if schema.id not in validators:
                text = json.loads(schema.data)
                jsonschema.Draft202012Validator.check_schema(text)
                validators[schema.id] = jsonschema.Draft202012Validator(text)
            value = json.loads(message.data)
            errors = sorted(validators[schema.id].iter_errors(value), key=str)
            for e in errors[:3]:
                where = "/".join(str(p) for p in e.absolute_path) or "(top)"
                problems.append(f"{topic} message {counts[topic]}: {where}: {e.message}")
            if topic == "/run" and value.get("type") == "start":
                fmt = value.get("format_version")
            if fmt is not None and fmt >= 4 and "t" in value:
                if as_time(message.log_time) != value["t"]:
                    problems.append(
                        f"{topic} message {counts[topic]}: log_time {message.log_time} is "
                        f"t = {as_time(message.log_time)!r}, the message says {value['t']!r}"
                    )
    summary = ", ".join(f"{t} {n}" for t, n in sorted(counts.items()))
    print(f"{path}: format {fmt}, {summary}: {'ok' if not problems else 'FAILED'}")
    return problems


def main() -> int:
    failed = False
    for path in sys.argv[1:]:
        problems = check(path)
        for p in problems[:20]:
            print(f"  {p}")
        failed |= bool(problems)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
