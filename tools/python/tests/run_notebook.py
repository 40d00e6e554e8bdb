"""Runs a notebook's code cells in order in one namespace, as Jupyter's kernel would
(matplotlib without a display), and fails on the first error: the examples are tested
without a Jupyter installation.

    GRANLOG_LOG=run.mcap python tools/python/tests/run_notebook.py tools/python/examples/quickstart.ipynb
"""
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

# GRANLOG_FIGURES=DIR: every figure a cell made is saved there, to be looked at.
figures = os.environ.get("GRANLOG_FIGURES")

notebook = json.load(open(sys.argv[1]))
namespace = {"__name__": "__main__"}
for k, cell in enumerate(notebook["cells"]):
    if cell["cell_type"] == "code":
        exec(compile("".join(cell["source"]), f"{sys.argv[1]} cell {k}", "exec"), namespace)
        for n in plt.get_fignums():
            if figures:
                os.makedirs(figures, exist_ok=True)
                plt.figure(n).savefig(os.path.join(figures, f"cell{k}-{n}.png"), dpi=80)
        plt.close("all")
print(f"{sys.argv[1]}: every cell ran")
