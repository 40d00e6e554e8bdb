"""Fixtures of the Python package's tests: the `granlog` command and the logs it records.

    GRANLOG_BIN=target/release/granlog python -m pytest tools/python/tests

GRANLOG_BIN names the command (default: `granlog` on the PATH, else the repository's
target/release/granlog); the logs go to pytest's temporary directory.
"""
import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import granlog

N, CPP = 3000, 40


def _binary() -> str:
    named = os.environ.get("GRANLOG_BIN")
    if named:
        return named
    found = shutil.which("granlog")
    if found:
        return found
    return str(Path(__file__).resolve().parents[3] / "target" / "release" / "granlog")


class Cli:
    """The granlog command, run in a work directory."""

    def __init__(self, binary: str, work: Path):
        self.binary, self.work = binary, work

    def __call__(self, *args: str) -> str:
        return subprocess.run([self.binary, *args], check=True, capture_output=True, text=True).stdout

    def json(self, *args: str):
        return json.loads(self(*args))

    def record(self, name: str, *extra: str) -> str:
        path = str(self.work / name)
        self("run", "--n", str(N), "--until-cpp", str(CPP), "--snapshot-every-cpp", "10",
             "--out", path, "--force", "-q", *extra)
        return path


@pytest.fixture(scope="session")
def cli(tmp_path_factory) -> Cli:
    binary = _binary()
    if not Path(binary).exists() and not shutil.which(binary):
        pytest.fail(f"no granlog command at {binary}: set GRANLOG_BIN")
    return Cli(binary, tmp_path_factory.mktemp("granlog"))


@pytest.fixture(scope="session")
def full(cli) -> str:
    return cli.record("full.mcap")


@pytest.fixture(scope="session")
def compact(cli) -> str:
    return cli.record("compact.mcap", "--record-collisions", "compact")


@pytest.fixture(scope="session")
def off(cli) -> str:
    return cli.record("off.mcap", "--record-collisions", "off")


@pytest.fixture(scope="session")
def all_records(full) -> dict:
    return granlog.open(full).collisions()


def bits(a) -> np.ndarray:
    """The bit patterns of a float64 array (for exact comparisons, NaN and -0.0 included)."""
    return np.asarray(a, dtype=np.float64).view(np.uint64)
