"""``interact demo``: the main job on the embedded default — the paper's impacts, headless.

Six characters of configs/paper.toml each take one impact of the paper's Figure 9 family
(weak and strong, straight and off-axis, high and low) from a scripted mock schedule, on
the simulated clock; the summary says how each reacted.
"""

from __future__ import annotations

import argparse

# The characters stand on a 3 x 2 grid (row 0 at z = 0, row 1 behind it at z = +spacing);
# pushes that send a character back (-z) go to row 0, the rest to row 1, so no two collide.
DEMO_SPACING = 3.0
DEMO_IMPACTS = (
    ("weak push to the chest", "at=1,force=weak,h=1.0,pos=0,dir=0"),
    ("strong push to the chest", "at=1,force=strong,h=1.0,pos=0,dir=0"),
    ("off-axis push: it pivots", "at=1,force=strong,h=1.0,pos=0,dir=45"),
    ("strong push to the back", "at=1,force=strong,h=1.0,pos=180,dir=0"),
    ("push below the centre of mass", "at=1,force=strong,h=0.5,pos=0,dir=0"),
    ("strong push from the side", "at=1,force=strong,h=1.0,pos=90,dir=0"),
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the paper's impacts on six characters (headless)",
                       description=__doc__.splitlines()[0])
    p.add_argument("--config", help="simulation config TOML (default: configs/paper.toml)")
    p.add_argument("--duration", type=float, default=12.0, metavar="S")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from interact.commands.simulate import build_world
    from sim import scenario

    specs = [f"{spec},id={i}" for i, (_, spec) in enumerate(DEMO_IMPACTS)]
    world_args = argparse.Namespace(config=args.config, dt=None, characters=len(specs),
                                    duration=args.duration, impact=specs)
    cfg, world = build_world(world_args, spacing=DEMO_SPACING)
    summary = scenario.run(world, args.duration)
    print(f"interact demo: {len(specs)} characters of {cfg.source}, {args.duration:g} s "
          "simulated, one impact each at t = 1 s")
    for (label, spec), line, seen in zip(DEMO_IMPACTS, summary.lines(), summary.states_seen,
                                         strict=True):
        print(f"  {label} ({spec})")
        print(f"    {line}; went through: {', '.join(sorted(seen))}")
    return 0
