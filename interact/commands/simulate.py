"""``interact simulate``: the paper's world on the simulated clock, deterministic, headless."""

from __future__ import annotations

import argparse
from dataclasses import replace

from common.errors import UserError
from common.paths import atomic_output, check_not_input
from interact.commands import check_number


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate characters and impacts on the simulated clock",
        description=(
            "Simulate N characters and scripted impacts, as fast as possible, "
            "deterministically. SPEC is key=value pairs separated by commas: at (s), "
            "force (N, or a preset: weak, strong), duration (s), h (m above the floor), "
            "pos (deg, azimuth from the front, counter-clockwise from above), "
            "dir (deg, turn from the inward radial), id (character)."
        ),
    )
    p.add_argument("--config", help="simulation config TOML (default: configs/paper.toml)")
    p.add_argument("--characters", type=int, default=1, metavar="N",
                   help="characters in the world, side by side (default 1)")
    p.add_argument("--impact", action="append", default=[], metavar="SPEC",
                   help="a Figure 9 impact \"at=S,force=N|weak|strong,h=M,pos=DEG,dir=DEG\" "
                        "(repeatable; see the README)")
    p.add_argument("--duration", type=float, default=10.0, metavar="S",
                   help="seconds simulated (default 10)")
    p.add_argument("--dt", type=float, metavar="S",
                   help="physics step in seconds (default: the config's)")
    p.add_argument("--rate", type=float, default=100.0, metavar="HZ",
                   help="CSV rows per second (Hz)")
    p.add_argument("--out", metavar="FILE.csv", help="write the trajectory CSV here")
    p.set_defaults(func=run)


def build_world(args: argparse.Namespace):
    """The config, world and impacts that ``simulate`` and ``demo`` share, validated."""
    from sim.config import load_sim_config
    from sim.impacts import parse_impact
    from sim.world import World

    cfg = load_sim_config(args.config)
    if args.dt is not None:
        if not 1e-5 <= args.dt <= 0.02:
            raise UserError(f"--dt {args.dt:g}: must be between 1e-05 and 0.02 s")
        cfg = replace(cfg, world=replace(cfg.world, dt=args.dt))
    if args.characters < 1:
        raise UserError(f"--characters {args.characters}: must be at least 1")
    check_number("--duration", args.duration, above=0)
    impacts = [parse_impact(spec, cfg, args.characters) for spec in args.impact]
    world = World(cfg, args.characters)
    for imp in impacts:
        world.schedule_impact(imp)
    return cfg, world


def run(args: argparse.Namespace) -> int:
    from sim import scenario
    from sim.trajectory import TrajectoryWriter

    check_number("--rate", args.rate, above=0)
    check_not_input(args.out, {"--config": args.config}, "--out")
    cfg, world = build_world(args)
    every = max(1, int(round(1.0 / (args.rate * world.dt))))
    if args.out:
        with atomic_output(args.out, "--out", newline="") as out:  # whole, or the old file kept
            writer = TrajectoryWriter(out)
            summary = scenario.run(
                world, args.duration, every,
                lambda w, s: writer.write(s, w.applied_force, w.applied_point, w.contacts()),
            )
    else:
        summary = scenario.run(world, args.duration, every)
    print(f"simulated {args.duration:g} s of {world.n} character(s) at dt={world.dt:g} s"
          f" ({cfg.source})")
    for line in summary.lines():
        print(line)
    if args.out:
        print(f"wrote {args.out}")
    return 0
