"""``interact bench pose``: keyframe poses per second for 1, 100 and 1,000 characters.

Measures what a frame of a mob costs: the correspondence step (integrating D), the
interpolation in Q and the behaviour cross-fade, on one core, for characters spread over the
keyframe space (walking phases, tilts of every falling direction, both behaviours), plus
forward kinematics of the same poses for reference.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

COUNTS = (1, 100, 1000)


def run(args: argparse.Namespace) -> dict:
    from sim.correspondence import Animator
    from sim.interpolation import PoseSpace
    from sim.keyframes import load_keyframe_set
    from sim.skeleton import forward_kinematics

    kset = load_keyframe_set(getattr(args, "keyframes", None))
    space = PoseSpace(kset)
    seconds = float(getattr(args, "seconds", 0.5))
    rng = np.random.default_rng(0)
    results = []
    for n in COUNTS:
        theta = np.column_stack([rng.uniform(-1.2, 1.2, n), rng.uniform(-np.pi, np.pi, n),
                                 rng.uniform(-1.5, 1.5, n)])
        rdot = rng.normal(0.0, 1.0, (n, 3))
        behavior = (rng.random(n) < 0.2).astype(int) % len(kset.behaviors)
        anim = Animator(space, n)
        anim.update(0.0, rdot, theta, behavior)
        frames, start = 0, time.perf_counter()
        while True:
            poses = anim.update(0.01, rdot, theta, behavior)
            frames += 1
            elapsed = time.perf_counter() - start
            if elapsed >= seconds and frames >= 3:
                break
        fk_frames, fk_start = 0, time.perf_counter()
        while True:
            forward_kinematics(kset.skeleton, poses)
            fk_frames += 1
            fk_elapsed = time.perf_counter() - fk_start
            if fk_elapsed >= seconds / 2 and fk_frames >= 3:
                break
        results.append({
            "characters": n,
            "poses_per_s": n * frames / elapsed,
            "ms_per_frame": 1e3 * elapsed / frames,
            "fk_ms_per_frame": 1e3 * fk_elapsed / fk_frames,
        })
    return {"results": results, "set": kset.path, "joints": kset.skeleton.n_joints}


def format_table(result: dict) -> str:
    lines = [f"keyframe poses ({result['set']}, {result['joints']} joints), one core",
             f"{'characters':>10}  {'poses/s':>10}  {'ms/frame':>9}  {'FK ms/frame':>11}"]
    for r in result["results"]:
        lines.append(f"{r['characters']:>10}  {r['poses_per_s']:>10.0f}  "
                     f"{r['ms_per_frame']:>9.3f}  {r['fk_ms_per_frame']:>11.3f}")
    return "\n".join(lines)
