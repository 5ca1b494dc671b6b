"""``interact bench sim``: the full step (controller + AI + physics) against bare ``mj_step``.

All run on the same compiled model with the characters standing, so the ratio is the cost
of the controller, AI and state machine per step: the compiled law (sim.kernels, what worlds
step with) and the numpy law it ports (``World(reference=True)``), each beside bare
``mj_step`` on a fresh world of the same model and the ``mj_step`` timed inside the full
steps. The three are measured in turns, ``ROUNDS`` times each, and each keeps its best:
on a loaded machine the other jobs only ever slow a measurement down.
"""

from __future__ import annotations

import argparse

COUNTS = (1, 10, 100, 1000)
ROUNDS = 3


def run(args: argparse.Namespace) -> dict:
    import mujoco
    import numpy as np

    from common.timing import calls_per_second
    from sim.config import load_sim_config
    from sim.world import World

    cfg = load_sim_config()
    results = []
    for n in COUNTS:
        world, numpy_world, bare_world = World(cfg, n), World(cfg, n, reference=True), \
            World(cfg, n)
        inside: list[int] = []

        def step(w: World = world, out: list[int] = inside) -> None:
            w.step()
            out.append(w.mj_step_ns)

        model, data = bare_world.model, bare_world.data
        kinds = {"full": step, "numpy": numpy_world.step,
                 "bare": lambda m=model, d=data: mujoco.mj_step(m, d)}
        best = dict.fromkeys(kinds, 0.0)
        for _ in range(ROUNDS):
            for kind, fn in kinds.items():
                best[kind] = max(best[kind], calls_per_second(fn, args.seconds / ROUNDS))
        results.append({
            "characters": n,
            "steps_per_s": round(best["full"], 1),
            "numpy_law_steps_per_s": round(best["numpy"], 1),
            "mujoco_only_steps_per_s": round(best["bare"], 1),
            "mj_step_in_full_step_us": round(float(np.median(inside)) / 1e3, 2),
        })
    return {"results": results}


def format_table(result: dict) -> str:
    lines = [f"{'characters':>10} {'full steps/s':>13} {'mj_step/s':>11} {'ratio':>6}"
             f" {'real time at 1 kHz':>19} {'mj_step in step':>16} {'ratio':>6}"
             f" {'numpy law steps/s':>18} {'ratio':>6}"]
    for r in result["results"]:
        bare = r["mujoco_only_steps_per_s"]
        inside = r["mj_step_in_full_step_us"]
        lines.append(f"{r['characters']:>10} {r['steps_per_s']:>13.0f}"
                     f" {bare:>11.0f} {bare / r['steps_per_s']:>5.1f}x"
                     f" {r['steps_per_s'] / 1000:>18.1f}x {inside:>13.1f} us"
                     f" {1e6 / r['steps_per_s'] / inside:>5.1f}x"
                     f" {r['numpy_law_steps_per_s']:>18.0f}"
                     f" {bare / r['numpy_law_steps_per_s']:>5.1f}x")
    return "\n".join(lines)
