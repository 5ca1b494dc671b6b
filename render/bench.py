"""``interact bench render``: frames per second for 1, 100 and 1,000 characters at 1280x720.

A frame is what a live view pays each refresh: build the scene from a snapshot (forward
kinematics, body-part instances, force arrows, HUD) and draw it headless, waiting for the GL
to finish (``glFinish``), without reading pixels back. Characters stand on a square grid,
a few of them tilted and pushed so arrows and shadows are in the frame; the camera frames
them all. The GL renderer's name is part of the result: on Mesa's llvmpipe the figures are
CPU-bound, on a GPU they are not.
"""

from __future__ import annotations

import argparse
import math
import time


def crowd(n: int, spacing: float = 1.6, seed: int = 0):
    """A snapshot of n characters on a grid, each with its own pose (random joint bends, so
    forward kinematics runs every frame); every 7th leans and takes a push."""
    import numpy as np

    from common import rotations as rot
    from render.snapshot import Snapshot
    from sim.skeleton import load_skeleton

    side = int(np.ceil(np.sqrt(n)))
    k = np.arange(n)
    r = np.stack([(k % side - (side - 1) / 2) * spacing, np.full(n, 0.8),
                  (k // side - (side - 1) / 2) * spacing], axis=1)
    rng = np.random.default_rng(seed)
    heading = rot.from_axis_angle(np.array([0.0, 1.0, 0.0]), rng.uniform(-np.pi, np.pi, n))
    lean = np.where(k % 7 == 3, 0.5, 0.0)
    quat = rot.mul(heading, rot.from_axis_angle(np.array([1.0, 0.0, 0.0]), lean))
    force = np.zeros((n, 3))
    force[k % 7 == 3] = [0.0, 0.0, -400.0]
    point = r + [0.0, 0.2, 0.15]
    joints = load_skeleton().n_joints
    bends = rot.exp(rng.normal(0.0, 0.12, (n, joints, 3)))
    return Snapshot(t=0.0, r=r, quat=quat, force=force, point=point, joint_quats=bends,
                    state=["upright"] * n, behavior=["walk_and_fall"] * n)


def run(args: argparse.Namespace) -> dict:
    import numpy as np

    from render.camera import Camera
    from render.offscreen import Offscreen, parse_size
    from render.snapshot import SceneBuilder, hud_blocks

    size = parse_size(args.size)
    counts = [int(c) for c in str(args.counts).split(",") if c.strip()]
    builder = SceneBuilder()
    results = []
    with Offscreen(size, samples=args.samples) as off:
        for n in counts:
            snap = crowd(n)
            cam = Camera(elevation=math.radians(25))
            cam.frame_points(np.concatenate([snap.r - [0, 0.8, 0], snap.r + [0, 0.7, 0]]))
            build_s = draw_s = 0.0
            frames = 0
            for _ in range(2):  # warm up: shader compile, buffer growth
                off.draw(builder.build(snap), cam)
            off.finish()
            start = time.perf_counter()
            while time.perf_counter() - start < args.seconds or frames < 3:
                t0 = time.perf_counter()
                snap.t = frames / 60.0
                scene = builder.build(snap, hud_blocks(snap, [f"{n} characters"]))
                t1 = time.perf_counter()
                off.draw(scene, cam)
                off.finish()
                t2 = time.perf_counter()
                build_s += t1 - t0
                draw_s += t2 - t1
                frames += 1
            results.append({
                "characters": n,
                "fps": round(frames / (build_s + draw_s), 1),
                "build_ms": round(build_s / frames * 1e3, 2),
                "draw_ms": round(draw_s / frames * 1e3, 2),
                "instances": int(len(scene.capsules) + len(scene.arrows)),
            })
        renderer = off.gl_renderer
    return {"results": results, "renderer": renderer, "size": list(size),
            "samples": off.samples}


def format_table(result: dict) -> str:
    w, h = result["size"]
    lines = [f"render bench at {w}x{h}, MSAA {result['samples'] or 'off'}, "
             f"GL renderer: {result['renderer']}",
             f"{'characters':>10} {'fps':>8} {'build ms':>9} {'draw ms':>8} {'instances':>10}"]
    for r in result["results"]:
        lines.append(f"{r['characters']:>10} {r['fps']:>8.1f} {r['build_ms']:>9.2f} "
                     f"{r['draw_ms']:>8.2f} {r['instances']:>10}")
    return "\n".join(lines)
