"""Shared helpers for the session tests: the CLI as a subprocess, the paper config."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from sim.config import load_sim_config

REPO = Path(__file__).resolve().parents[2]


def _cli(*args: object, timeout: float = 90.0, **kw) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    return subprocess.run([sys.executable, "-m", "interact", *map(str, args)], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout, env=env, **kw)


@pytest.fixture(scope="session")
def cli():
    """Run ``interact ARGS...`` (no display); returns the CompletedProcess."""
    return _cli


@pytest.fixture(scope="session")
def cfg():
    return load_sim_config()


@pytest.fixture(scope="session")
def repo() -> Path:
    return REPO
