"""``interact bench sim``: the full step (controller + physics) against bare ``mj_step``.

Both run on the same compiled model with the characters standing, so the ratio is the cost
of the paper's controller, AI and state machine per step.
"""

from __future__ import annotations

import argparse

COUNTS = (1, 10, 100, 1000)


def run(args: argparse.Namespace) -> dict:
    import mujoco
    import numpy as np

    from common.timing import calls_per_second
    from sim.config import load_sim_config
    from sim.world import World

    cfg = load_sim_config()
    results = []
    for n in COUNTS:
        world = World(cfg, n)
        inside: list[int] = []

        def step(w: World = world, out: list[int] = inside) -> None:
            w.step()
            out.append(w.mj_step_ns)

        full = calls_per_second(step, args.seconds)
        bare_world = World(cfg, n)
        model, data = bare_world.model, bare_world.data
        bare = calls_per_second(lambda m=model, d=data: mujoco.mj_step(m, d), args.seconds)
        results.append({
            "characters": n,
            "steps_per_s": round(full, 1),
            "mujoco_only_steps_per_s": round(bare, 1),
            "mj_step_in_full_step_us": round(float(np.median(inside)) / 1e3, 2),
        })
    return {"results": results}


def format_table(result: dict) -> str:
    lines = [f"{'characters':>10} {'full steps/s':>13} {'mj_step/s':>11} {'ratio':>6}"
             f" {'real time at 1 kHz':>19} {'mj_step in step':>16} {'ratio':>6}"]
    for r in result["results"]:
        ratio = r["mujoco_only_steps_per_s"] / r["steps_per_s"]
        inside = r["mj_step_in_full_step_us"]
        lines.append(f"{r['characters']:>10} {r['steps_per_s']:>13.0f}"
                     f" {r['mujoco_only_steps_per_s']:>11.0f} {ratio:>5.1f}x"
                     f" {r['steps_per_s'] / 1000:>18.1f}x {inside:>13.1f} us"
                     f" {1e6 / r['steps_per_s'] / inside:>5.1f}x")
    return "\n".join(lines)
