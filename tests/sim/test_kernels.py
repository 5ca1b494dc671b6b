"""The compiled law (sim.kernels) against the numpy law it ports (``World(reference=True)``):
step by step on the Figure 9 grid's pushes, through stepping, falling, lying and standing up,
with a walking goal, a heading goal, held device forces and torques."""

from __future__ import annotations

import itertools
import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sim import controller, kernels, state
from sim.config import load_sim_config
from sim.world import World
from tests.sim.conftest import isolated, push

CFG = isolated(load_sim_config())
FIG9 = tuple(itertools.product((0.0, 0.5, 1.0), (-45.0, 0.0, 45.0), (-45.0, 0.0, 45.0)))
LAW = ("state", "state_since", "foot", "swing_end", "lost", "cop", "stand_axis",
       "stand_angle", "stand_twist", "stand_pivot")


def _worlds() -> tuple[World, World]:
    """The reference and the compiled world, alike: every Figure 9 condition weak and strong,
    then a character walking to a goal, one turning to a heading, one held by a device."""
    impacts = [push(CFG.impacts.magnitude(s), h=h, pos=p, dir=d)
               for s in ("weak", "strong") for h, p, d in FIG9]
    n = len(impacts) + 3
    worlds = (World(CFG, n, reference=True), World(CFG, n))
    for w in worlds:
        for i, imp in enumerate(impacts):
            w.schedule_impact(replace(imp, id=i))
        w.schedule_impact(replace(impacts[-1], id=n - 3, at=1.5))  # the walker, pushed too
        w.ai.set_goal([n - 3], position=w.state().r[n - 3] + [1.0, 0.0, -0.5])
        w.ai.set_goal([n - 2], heading=np.radians(60.0))
    return worlds


def _hold(world: World, k: int) -> None:
    """A device's push on the last character: on and off, force at a point and a couple."""
    i = [world.n - 1]
    if k % 1500 == 500:
        world.set_external_force(i, np.array([[60.0, 0.0, 90.0]]),
                                 world.state().r[i] + [0.1, 0.5, 0.0])
        world.set_external_torque(i, np.array([[0.0, 15.0, 0.0]]))
    elif k % 1500 == 700:
        world.clear_external_forces()


def test_the_compiled_law_is_the_numpy_law_step_by_step():
    """From the same state, a step of each gives the same wrench, controller, AI and
    reading of the physics: to the bit wherever only + - * / and sqrt enter, within 1e-12
    where numpy's SIMD arcsin, arctan2 or hypot and the C library's differ in the last bit
    (θ, θ̇ and the heading frame; the wrench while standing up, through quat.log). Where
    anything differs the compiled world goes on from the reference's state, so that no
    difference is carried into the next step."""
    ref, fast = _worlds()
    seen = set()
    exact = 0
    steps = 5000
    for k in range(steps):
        _hold(ref, k)
        _hold(fast, k)
        ref.step()
        fast.step()
        for name in LAW:
            a, b = getattr(ref.controller, name), getattr(fast.controller, name)
            if a.dtype.kind in "ib":
                np.testing.assert_array_equal(a, b, err_msg=f"{name}, step {k}")
            else:
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12,
                                           err_msg=f"{name}, step {k}")
        np.testing.assert_array_equal(ref.ai.behavior, fast.ai.behavior)
        np.testing.assert_allclose(fast.data.xfrc_applied, ref.data.xfrc_applied, rtol=1e-12,
                                   atol=1e-9, err_msg=f"the wrench, step {k}")
        np.testing.assert_allclose(fast._kbuf, ref._kbuf, rtol=1e-12, atol=1e-12,
                                   err_msg=f"the reading, step {k}")
        for name in ("applied_force", "applied_point"):
            np.testing.assert_array_equal(getattr(ref, name), getattr(fast, name))
        seen.update(ref.controller.state.tolist())
        exact += np.array_equal(fast.data.xfrc_applied, ref.data.xfrc_applied)
        if not (np.array_equal(fast._kbuf, ref._kbuf) and all(
                np.array_equal(getattr(ref.controller, m), getattr(fast.controller, m))
                for m in LAW)):
            fast.restore_state(ref.save_state())
    assert seen == {state.UPRIGHT, state.FALLING, state.FALLEN, state.STANDING_UP}
    assert ref.ai.behavior.tolist() == fast.ai.behavior.tolist()
    assert exact > 0.9 * steps  # the wrench to the bit (on this grid: 97 %)


def test_the_kernels_constants_are_the_numpy_laws():
    """sim.kernels keeps its own copies (numba freezes what it reads as constants, and its
    disk cache only knows its own file's edits): they must be those of sim.state and
    sim.controller."""
    assert (kernels.UPRIGHT, kernels.FALLING, kernels.FALLEN, kernels.STANDING_UP) == \
        (state.UPRIGHT, state.FALLING, state.FALLEN, state.STANDING_UP)
    assert (kernels.WALK_AND_FALL, kernels.STAND_UP) == (state.WALK_AND_FALL, state.STAND_UP)
    assert kernels._EDGE == controller._EDGE


@pytest.mark.parametrize("name", ["reference", "compiled"])
def test_either_law_restores_the_others_state(name):
    """One state for both: a compiled world goes on from a reference world's saved state
    (and back) as the world it came from would."""
    src, dst = _worlds() if name == "reference" else _worlds()[::-1]
    for k in range(700):
        _hold(src, k)
        src.step()
    saved = src.save_state()
    dst.restore_state(saved)
    for _ in range(50):
        src.step()
        dst.step()
    np.testing.assert_allclose(dst._kbuf, src._kbuf, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(dst.controller.state, src.controller.state)


def test_a_world_is_built_with_its_kernels_compiled_so_its_first_step_compiles_nothing():
    """A live session's first tick must not wait for numba (seconds on a cold cache): the
    world compiles (or loads) every kernel its step calls when it is built. Checked in a fresh
    process, where nothing is compiled yet: steps, with 0, 1 and more contacts (the contact
    arrays' layouts), add no overload to any kernel."""
    code = (
        "from sim import kernels\n"
        "from sim.config import load_sim_config\n"
        "from sim.world import World\n"
        "ks = (kernels.control, kernels.read_physics)\n"
        "assert [len(k.overloads) for k in ks] == [0, 0]\n"
        "w = World(load_sim_config(), 2)\n"
        "built = [len(k.overloads) for k in ks]\n"
        "for _ in range(300):\n"
        "    w.step()\n"
        "assert built == [1, 2] and [len(k.overloads) for k in ks] == built, built\n"
        "print('ok')\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=300, cwd=Path(__file__).resolve().parents[2])
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


def test_what_the_cache_lacks_is_compiled_in_a_child_and_only_loaded_here(tmp_path):
    """Compiling leaves the compiler's objects behind in its process (a cold replay peaked at
    245 MB, a warm one at 190): on a cold cache the kernel is compiled by a child that fills
    the cache, and this process only loads it (a cache hit, no miss). Checked in a fresh
    process on an empty cache directory, with a small kernel."""
    code = ("from sim import kernels\n"
            "kernels.compile_for(kernels._clip1, (1.0,))\n"
            "s = kernels._clip1.stats\n"
            "print(sum(s.cache_hits.values()), sum(s.cache_misses.values()))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=300, cwd=Path(__file__).resolve().parents[2],
                       env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)})
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["1", "0"]
    assert list(tmp_path.rglob("kernels._clip1-*.nbi"))


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0 or not shutil.which("setpriv"),
                    reason="needs root to run the world as a user who can write no cache")
def test_a_user_who_can_write_no_cache_still_gets_a_compiled_world():
    """As ``nobody`` (HOME unwritable, the checkout read-only to it: an install in a system
    site-packages) numba has nowhere to cache and ``cache=True`` used to fail at import; the
    kernels then cache in the temporary directory, and the world steps."""
    code = ("from sim import kernels\nfrom sim.config import load_sim_config\n"
            "from sim.world import World\nw = World(load_sim_config())\nw.step()\n"
            "print(kernels.numba.config.CACHE_DIR)\n")
    r = subprocess.run(["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups",
                        sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=300, cwd=Path(__file__).resolve().parents[2],
                       env={**{k: v for k, v in os.environ.items()
                               if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")},
                            # egl: mujoco's glfw import probes glfw in a child python
                            "HOME": "/nonexistent", "MUJOCO_GL": "egl"})
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().startswith(tempfile.gettempdir()), r.stdout
