"""Runs the code of an example, in order, in one namespace, as Jupyter's kernel would
(matplotlib without a display), and fails on the first error: the examples are tested
without a Jupyter installation, so they cannot rot.

    GRANLOG_LOG=run.mcap python tools/python/tests/run_examples.py tools/python/examples/quickstart.ipynb
    GRANLOG_LOG=run.mcap python tools/python/tests/run_examples.py docs/python.md

A notebook: its code cells. A Markdown file: its ```python blocks (indented blocks and
other languages are not run). The code runs in a temporary directory (or in
GRANLOG_FIGURES=DIR, where every figure it saves, and every figure left open after a
notebook cell, is kept to be looked at); GRANLOG_LOG is made absolute first.
"""
import json
import os
import re
import sys
import tempfile

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def blocks(path):
    """(name, code) of each piece of code of the example, in order."""
    if path.endswith(".ipynb"):
        cells = json.load(open(path))["cells"]
        return [(f"{path} cell {k}", "".join(c["source"])) for k, c in enumerate(cells) if c["cell_type"] == "code"]
    text = open(path).read()
    found = re.finditer(r"^```python\n(.*?)^```", text, flags=re.S | re.M)
    return [(f"{path} block at line {text[: m.start()].count(chr(10)) + 1}", m.group(1)) for m in found]


example = os.path.abspath(sys.argv[1])
if os.environ.get("GRANLOG_LOG"):
    os.environ["GRANLOG_LOG"] = os.path.abspath(os.environ["GRANLOG_LOG"])
out = os.environ.get("GRANLOG_FIGURES") or tempfile.mkdtemp(prefix="granlog-example-")
os.makedirs(out, exist_ok=True)
os.chdir(out)
code = blocks(example)
if not code:
    sys.exit(f"{example}: no code to run")
namespace = {"__name__": "__main__"}
for k, (name, source) in enumerate(code):
    exec(compile(source, name, "exec"), namespace)
    for n in plt.get_fignums() if example.endswith(".ipynb") else []:
        plt.figure(n).savefig(f"cell{k}-{n}.png", dpi=80)
    plt.close("all")
print(f"{sys.argv[1]}: all {len(code)} pieces of code ran (output in {out})")
