"""Fixtures for every test package: an X display for glfw windows (the renderer's window,
the live session's window); and the world's compiled kernels, built before the first test."""

from __future__ import annotations

import os
import shutil
import subprocess

import pytest


def pytest_sessionstart(session: pytest.Session) -> None:
    """Compile sim.kernels into numba's disk cache once, before any test: on a fresh checkout
    (CI) a test that starts ``interact`` in a child process then loads them in a fraction of
    a second instead of compiling them (seconds) inside its own time limits."""
    from sim.config import load_sim_config
    from sim.world import World

    World(load_sim_config()).step()


@pytest.fixture(scope="session")
def display():
    """An X display for glfw: the caller's DISPLAY, else an Xvfb we start (skip if absent)."""
    if os.environ.get("DISPLAY"):
        yield os.environ["DISPLAY"]
        return
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        pytest.skip("no DISPLAY and no Xvfb (./dev.sh installs xvfb)")
    # Xvfb picks a free display itself and writes its number to us (-displayfd): choosing one
    # here raced with other test runs on the machine, which then shared (and closed) ours
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen([xvfb, "-displayfd", str(write_fd), "-screen", "0", "800x600x24",
                             "-nolisten", "tcp"], pass_fds=(write_fd,),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write_fd)
    with os.fdopen(read_fd) as f:
        number = f.readline().strip()  # once the server is ready; "" if it died
    if not number.isdigit():
        proc.kill()
        pytest.fail("Xvfb did not start")
    n = int(number)
    os.environ["DISPLAY"] = f":{n}"
    try:
        yield f":{n}"
    finally:
        del os.environ["DISPLAY"]
        proc.terminate()
        proc.wait(timeout=5)
