#!/usr/bin/env python3
"""Fetches Foxglove's published JSON schemas (the npm package @foxglove/schemas) into a
directory, one NAME.json per schema (SceneUpdate.json for foxglove.SceneUpdate, ...),
for tools/python/check_export.py.

    python tools/python/foxglove_schemas.py DIR [VERSION]

The package ships them as a JavaScript module of `exports.NAME = {...};` object
literals, which are JSON; no JavaScript runtime is needed.
"""

import io
import json
import re
import sys
import tarfile
import urllib.request


def main() -> int:
    out = sys.argv[1]
    version = sys.argv[2] if len(sys.argv) > 2 else "2.1.0"
    url = f"https://registry.npmjs.org/@foxglove/schemas/-/schemas-{version}.tgz"
    with urllib.request.urlopen(url, timeout=60) as r:
        data = r.read()
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        text = tar.extractfile("package/dist/jsonschema/index.js").read().decode()
    import os

    os.makedirs(out, exist_ok=True)
    parts = re.split(r"\nexports\.(\w+) = ", text)
    written = 0
    for name, body in zip(parts[1::2], parts[2::2]):
        body = body[: body.rfind("};") + 1]
        try:
            schema = json.loads(body)
        except json.JSONDecodeError:
            continue  # the module's own statements, not schemas
        with open(f"{out}/{name}.json", "w") as f:
            json.dump(schema, f, indent=1)
        written += 1
    print(f"{written} Foxglove schemas ({version}) in {out}")
    return 0 if written > 40 else 1


if __name__ == "__main__":
    sys.exit(main())
