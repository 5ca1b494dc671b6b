"""Fixtures for the renderer's tests: one headless EGL renderer (the X display for the glfw
window tests is tests/conftest.py's ``display``)."""

from __future__ import annotations

import pytest

from render.offscreen import Offscreen


@pytest.fixture(scope="module")
def off():
    """A small single-sample headless renderer (its depth buffer can be read)."""
    with Offscreen((240, 180), samples=0) as o:
        yield o
