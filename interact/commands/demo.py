"""``interact demo``: the main job on the embedded default — the paper's impacts.

With a display (DISPLAY set and a glfw window opens) and without ``--headless``: the live
windowed session on one character of configs/paper.toml, to poke with the mouse, with the
paper's experiment (random Figure 9 impacts, one every 3 s) on the I key; the HUD says which
keys do what. Otherwise six characters each take one impact of the paper's Figure 9 family
(weak and strong, straight and off-axis, high and low) on the simulated clock; the run is
rendered to ``out/demo.mp4`` and a contact sheet of key frames, ``out/demo.png``, and a
summary says how each character reacted.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from interact.commands import check_number
from interact.commands.keyframes import add_keyframes_option
from interact.commands.run import add_overlay_option

# The characters stand on the config's 3 x 2 grid (row 0 at z = 0, row 1 behind it at +z);
# pushes that send a character back (-z) go to row 0, the rest to row 1, so no two collide.
DEMO_IMPACTS = (
    ("weak push to the chest", "at=1,force=weak,h=1.0,pos=0,dir=0"),
    ("strong push to the chest", "at=1,force=strong,h=1.0,pos=0,dir=0"),
    ("off-axis push: it pivots", "at=1,force=strong,h=1.0,pos=0,dir=45"),
    ("strong push to the back", "at=1,force=strong,h=1.0,pos=180,dir=0"),
    ("push below the centre of mass", "at=1,force=strong,h=0.5,pos=0,dir=0"),
    ("strong push from the side", "at=1,force=strong,h=1.0,pos=90,dir=0"),
)


HEADLESS_DURATION = 12.0  # s simulated
HINT = ["interact demo: drag the character to push it",
        "I: the paper's impacts (Figure 9, one every 3 s), I again to stop",
        "P: replay the last push (edit the keyframes, save, P again); G: the old set's ghost",
        "O: the physics overlay (the body MuJoCo simulates, contacts, centre of pressure)"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the paper's impacts: a window to poke a character (with "
                                    "a display), else six characters rendered headless",
                       description=__doc__.splitlines()[0])
    p.add_argument("--config", help="simulation config TOML (default: configs/paper.toml)")
    p.add_argument("--headless", action="store_true",
                   help="the headless run even with a display")
    p.add_argument("--duration", type=float, metavar="S",
                   help=f"headless: seconds simulated (default {HEADLESS_DURATION:g}); "
                        "window: close after S seconds (default: when you close it)")
    p.add_argument("--out", default="out", metavar="DIR",
                   help="headless: where demo.mp4/png go")
    p.add_argument("--size", default="1280x720", metavar="WxH",
                   help="headless video size in pixels (default 1280x720)")
    p.add_argument("--fps", type=float, default=30.0,
                   help="headless video frames per second (default 30)")
    p.add_argument("--no-video", action="store_true",
                   help="headless: only simulate and summarise")
    add_keyframes_option(p)
    add_overlay_option(p)
    p.set_defaults(func=run)


def use_window(args: argparse.Namespace) -> bool:
    """The window unless --headless, when a display is there and a window opens on it."""
    from interact.frontend import window_available

    return not args.headless and window_available()


def run(args: argparse.Namespace) -> int:
    check_number("--duration", args.duration, above=0)
    check_number("--fps", args.fps, above=0, at_most=240)
    return _windowed(args) if use_window(args) else _headless(args)


def _windowed(args: argparse.Namespace) -> int:
    """The live session on one character, in the window, until it closes."""
    import sys

    from interact.commands.run import finish
    from interact.frontend import run_windowed
    from interact.session_config import SessionOptions, load_session_config

    cfg, _, _ = load_session_config(args.config)
    print(f"interact demo: one character of {cfg.source} in a window: drag it to push it, "
          "I for the paper's impacts, P replay the last push, space pause, R reset, Esc quit",
          flush=True)
    opts = SessionOptions(sim=cfg, n_characters=1, clock="wall", duration=args.duration,
                          source="demo", argv=sys.argv[1:])
    return finish(run_windowed(opts, title="interact demo", hint=HINT,
                               keyframes=args.keyframes, overlay=args.overlay), quiet=False)


def _headless(args: argparse.Namespace) -> int:
    from interact.commands.simulate import build_world
    from render.snapshot import KeyframePoser
    from sim import scenario

    # loaded first: a set that does not load is refused before anything runs
    poser = KeyframePoser(args.keyframes) if args.keyframes or not args.no_video else None
    if args.duration is None:
        args.duration = HEADLESS_DURATION
    specs = [f"{spec},id={i}" for i, (_, spec) in enumerate(DEMO_IMPACTS)]
    world_args = argparse.Namespace(config=args.config, dt=None, characters=len(specs),
                                    duration=args.duration, impact=specs)
    cfg, world = build_world(world_args)
    states, forces, points, contacts = [], [], [], []

    def keep(w, s):
        states.append(s)
        forces.append(w.applied_force.copy())
        points.append(w.applied_point.copy())
        contacts.append(w.contacts())

    summary = scenario.run(world, args.duration, sample_every=10, on_sample=keep)
    print(f"interact demo: {len(specs)} characters of {cfg.source}, {args.duration:g} s "
          "simulated, one impact each at t = 1 s")
    for (label, spec), line, seen in zip(DEMO_IMPACTS, summary.lines(), summary.states_seen,
                                         strict=True):
        print(f"  {label} ({spec})")
        print(f"    {line}; went through: {' -> '.join(seen)}")
    if not args.no_video:
        _render(args, cfg, states, forces, points, contacts, poser)
    return 0


def _render(args: argparse.Namespace, cfg, states, forces, points, contacts, poser) -> None:
    import math

    import numpy as np

    from common.errors import UserError
    from common.progress import Progress
    from render.camera import Camera
    from render.offscreen import parse_size
    from render.overlay import PhysicsOverlay
    from render.trajectory import Trajectory, reaction_sheet, render_trajectory

    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {out}: cannot create: {exc.strerror}") from None
    traj = Trajectory.from_states(states, np.stack(forces), np.stack(points), source="demo",
                                  contacts=contacts)
    overlay = PhysicsOverlay.of_config(cfg, on=True) if args.overlay else None
    video = out / "demo.mp4"
    # From the front-left and a little above: the pushes run mostly along z.
    camera = Camera(azimuth=math.radians(55.0), elevation=math.radians(18.0))
    bar = Progress(None, "render demo.mp4", unit="frames")

    def progress(done: int, total: int) -> None:
        bar.total = total
        bar.set(done)

    frames = render_trajectory(traj, video, size=parse_size(args.size), fps=args.fps,
                               camera=camera, pose_fn=poser, progress=progress,
                               overlay=overlay)
    bar.close()
    labels = [f"#{i} {label}: {spec}" for i, (label, spec) in enumerate(DEMO_IMPACTS)]
    sheet = reaction_sheet(traj, out / "demo.png", labels, pose_fn=poser, overlay=overlay)
    print(f"wrote {video} ({frames} frames) and {sheet}")
