"""The `mcap` package's own hook for granlog's binary channels: a DecoderFactory for the
`granlog.columns` message encoding, so that plain `mcap` users get decoded messages.

    from mcap.reader import make_reader
    from granlog.decoder import DecoderFactory
    with open("granlog.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, batch in reader.iter_decoded_messages("/collisions"):
            batch.columns["i"], batch.columns["j"], batch.header["first_index"]

The JSON channels (`/run`, `/energy`, `/log`) decode to dicts; each binary message
decodes to a `Columns`: its `header` (a dict of the header fields) and its
`columns` (a dict of numpy arrays), as the layout document embedded in the file as the
channel's schema describes them (docs/format.md §3-4), for every layout version. What a
message does not store stays out: from format 4 on a collision batch has no `eps`, and a
compact batch (`record.collisions` = compact) holds `i`, `j` and `t_corr` only. The
derived values (eps; a compact log's t and g) and the joined snapshots need the log
around the message: `granlog.open(path)` gives them.
"""

import json
from dataclasses import dataclass
from typing import Any, Callable, Dict, Optional

import numpy as np

try:  # the base class, when the mcap package is there (it is what calls us)
    from mcap.decoder import DecoderFactory as _Base
except ImportError:  # pragma: no cover
    _Base = object

ENCODING = "granlog.columns"


@dataclass
class Columns:
    """One decoded `granlog.columns` message."""

    schema: str
    header: Dict[str, Any]
    columns: Dict[str, np.ndarray]

    def __len__(self) -> int:
        return int(self.header["count"])


def _column_list(layout: dict, header: dict) -> list:
    # Layout 3 of /collisions: the columns of the header's kind.
    by_kind = layout.get("columns_by_kind")
    if by_kind is not None:
        kind = str(header["kind"])
        if kind not in by_kind:
            raise ValueError(f"{layout['name']}: unknown kind {kind}")
        return by_kind[kind]
    return layout["columns"]


def decode(layout: dict, data: bytes) -> Columns:
    """Decodes one message by its layout document; ValueError if the bytes do not fit."""
    buf = memoryview(data)
    header, at = {}, 0
    for field in layout["header"]:
        dtype = np.dtype(field["dtype"])
        if at + dtype.itemsize > len(buf):
            raise ValueError(f"{layout['name']}: message truncated in its header")
        header[field["name"]] = np.frombuffer(buf, dtype, 1, at)[0].item()
        at += dtype.itemsize
    n = int(header["count"])
    out = {}
    for col in _column_list(layout, header):
        dtype = np.dtype(col["dtype"])
        size = n * dtype.itemsize
        if at + size > len(buf):
            raise ValueError(f"{layout['name']}: {len(buf)} bytes, its columns need more")
        if col.get("shuffle"):
            planes = np.frombuffer(buf, np.uint8, size, at).reshape(dtype.itemsize, n)
            values = np.ascontiguousarray(planes.T).view(dtype).reshape(n)
        else:
            values = np.frombuffer(buf, dtype, n, at).copy()
        if col.get("delta") == "bits":
            stored = values.view(np.dtype(col["stored_dtype"]))
            values = np.cumsum(stored, dtype=np.uint64).view(dtype)
        out[col["name"]] = values
        at += size
    if at != len(buf):
        raise ValueError(f"{layout['name']}: {len(buf)} bytes, its layout accounts for {at}")
    return Columns(layout.get("name", "?"), header, out)


class DecoderFactory(_Base):
    """Decodes every channel of a granlog log for `mcap.reader`'s
    `iter_decoded_messages()`: the `granlog.columns` ones (`/collisions`, `/snapshots`)
    to `Columns`, the `json` ones to dicts."""

    def decoder_for(self, message_encoding: str, schema) -> Optional[Callable[[bytes], Any]]:
        # The JSON channels too (/run, /energy, /log), so that one factory reads a log.
        if message_encoding == "json":
            return json.loads
        if message_encoding != ENCODING or schema is None or schema.encoding != ENCODING:
            return None
        layout = json.loads(schema.data)
        return lambda data: decode(layout, data)
