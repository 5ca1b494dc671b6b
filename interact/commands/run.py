"""``interact run``: a live session (devices → forces on characters → world), recorded."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from interact.commands import check_number
from interact.commands.keyframes import add_keyframes_option

DESCRIPTION = """\
A live session: device samples become forces on the characters at a fixed step (1 kHz by
default, [world] dt), paced by the wall clock, optionally recorded to MCAP. A device is a URL
or a device file, with an optional route after '#': character=I, h=M and pos_deg=DEG (a body
surface point as for an impact) or point=X,Y,Z (in S_r, m), frame=world|body|heading,
hold_s=S (how long a sample is held; 0 = until the next), torque=true. Example:
  interact run --device 'bota:///dev/ttyUSB0#h=1.2&pos_deg=0' --record push.mcap
The config may add [session] (rate_hz, spin_us, max_catchup, realtime, state_rate_hz,
flush_ms, max_samples_per_tick) and [[device]] tables (url plus route keys).
Handles and pose inputs (falcon://, diy-handle://, spacemouse://, mock://handle) drive a
proxy body through a spring-damper (configs/coupling.toml; a [coupling] table in the config,
or [device.coupling] in a [[device]] table, overrides its keys) and feel its contacts back.
With a display and without --headless the renderer's window opens (drag a character to push
it; space pauses, R resets, S slows down, O shows the physics overlay, Esc stops). Ctrl-C
(SIGINT) or SIGTERM ends the session and closes the recording cleanly."""


def add_session_arguments(p: argparse.ArgumentParser) -> None:
    """Options ``run`` shares with ``replay``."""
    add_keyframes_option(p, help="keyframe set TOML that poses the characters in the window "
                           "or video (default: configs/keyframes/paper.toml)")
    p.add_argument("--record", metavar="FILE.mcap", help="record the session to this MCAP file")
    p.add_argument("--headless", action="store_true", help="no window, even with a display")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    p.add_argument("--quiet", action="store_true", help="no status line every second")
    p.add_argument("--foxglove", nargs="?", const="127.0.0.1:8765", metavar="HOST:PORT",
                   help="serve the session to Foxglove over its WebSocket protocol (~60 Hz; "
                        "default 127.0.0.1:8765; needs interact[foxglove])")
    add_overlay_option(p)


def add_overlay_option(p: argparse.ArgumentParser) -> None:
    """``--overlay``, as ``run``, ``replay`` and ``demo`` take it."""
    p.add_argument("--overlay", action="store_true",
                   help="show the physics overlay from the start: the body MuJoCo simulates, "
                        "its contacts with their normal forces, the centre of pressure in the "
                        "feet's region (the window's O key toggles it)")


def foxglove_address(args: argparse.Namespace) -> str | None:
    """``--foxglove``'s address, checked now (a wrong one fails before anything starts),
    and said where to point Foxglove."""
    if args.foxglove is None:
        return None
    from interact.foxglove import parse_address

    host, port = parse_address(args.foxglove)
    print(f"Foxglove: open ws://{host}:{port} (Open connection -> Foxglove WebSocket)",
          file=sys.stderr, flush=True)
    return f"{host}:{port}"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="a live session with devices (recorded, replayable)",
                       description=DESCRIPTION, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--config", help="session/simulation config TOML (default: "
                                    "configs/paper.toml)")
    p.add_argument("--device", action="append", default=[], metavar="URL",
                   help="a device URL or file, with an optional '#route' (repeatable)")
    p.add_argument("--characters", type=int, default=1, metavar="N",
                   help="characters in the world (default 1)")
    p.add_argument("--rate", type=_rate, metavar="HZ|auto",
                   help="loop rate in Hz (sets the step 1/HZ s); auto: the highest of "
                        "1000/500/250 Hz this machine holds, measured at the start")
    p.add_argument("--sim-clock", action="store_true",
                   help="simulated clock, as fast as possible (mock devices; needs --duration)")
    p.add_argument("--no-realtime", action="store_true",
                   help="do not ask for SCHED_FIFO scheduling")
    p.add_argument("--video", metavar="FILE.mp4", help="with --headless: render the live "
                                                       "session into this video")
    add_session_arguments(p)
    p.set_defaults(func=run)


def _rate(text: str) -> float | str:
    """``--rate``: a number of Hz or ``auto``."""
    if text == "auto":
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: a rate in Hz or auto") from None


def status_printer(quiet: bool, target_hz: float = 0.0):
    """One status line per second on stderr: the achieved rate beside the one asked for."""
    if quiet:
        return None
    of = f" of {target_hz:.0f}" if target_hz else ""

    def show(s: dict[str, Any]) -> None:
        devs = "  ".join(f"[{d['index']}] {d['rate_hz']:.0f} Hz"
                         f"{'' if d['connected'] else ' DISCONNECTED'}" for d in s["devices"])
        print(f"t {s['t']:7.1f} s  loop {s['rate_hz']:6.1f}{of} Hz  late p99 "
              f"{s['lateness_us']['p99']:5.0f} us  overruns {s['overruns']}  {devs}",
              file=sys.stderr, flush=True)

    return show


def finish(result, quiet: bool) -> int:
    """Print the summary; a recording that failed is an error (exit 2)."""
    if result is None:
        print("interact: error: the session ended without a result", file=sys.stderr)
        return 2
    if not quiet:
        for line in result.lines():
            print(line)
    if result.error:
        print(f"interact: error: {result.error}; the session stopped and kept what it had",
              file=sys.stderr)
        return 2
    return 0


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from common.errors import UserError
    from common.paths import check_writable
    from interact.frontend import display_available, run_video, run_windowed
    from interact.session import run_session
    from interact.session_config import (
        SessionOptions,
        device_entries,
        load_session_config,
        loop_settings,
        session_coupling,
        with_rate,
    )

    if args.characters < 1:
        raise UserError(f"--characters {args.characters}: must be at least 1")
    check_number("--duration", args.duration, above=0)
    if args.rate != "auto":
        check_number("--rate", args.rate, above=0)
    if args.sim_clock and args.duration is None:
        raise UserError("--sim-clock runs as fast as possible: give --duration")
    if args.video and not args.headless:
        raise UserError("--video renders headless: add --headless")
    cfg, sess, tables = load_session_config(args.config)
    loop, rec, rate = loop_settings(sess)
    cfg = with_rate(cfg, (None if args.rate == "auto" else args.rate) or rate)
    rate_choice = {}
    if args.rate == "auto" and not args.sim_clock:
        rate_choice = _auto_rate(cfg, args.characters, args.quiet)
        cfg = with_rate(cfg, rate_choice["rate_hz"])
    if args.no_realtime:
        loop = replace(loop, realtime=False)
    if args.record:
        check_writable(args.record, "--record")
    coupling = session_coupling(cfg)
    opts = SessionOptions(
        sim=cfg, n_characters=args.characters, coupling=coupling,
        devices=device_entries(args.device, tables, args.characters, coupling),
        clock="sim" if args.sim_clock else "wall", speed=None if args.sim_clock else 1.0,
        duration=args.duration, record=args.record, loop=loop, rec=rec,
        foxglove=foxglove_address(args),
        source="live" if not args.sim_clock else "simulated clock", argv=sys.argv[1:],
        rate_choice=rate_choice)
    if args.video:
        return finish(run_video(opts, args.video, args.keyframes, args.overlay), args.quiet)
    if not args.headless and display_available() and not args.sim_clock:
        return finish(run_windowed(opts, keyframes=args.keyframes, overlay=args.overlay),
                      args.quiet)
    return finish(run_session(opts, on_status=status_printer(args.quiet, 1.0 / cfg.world.dt),
                              on_advice=None if args.quiet else _say), args.quiet)


def _say(line: str) -> None:
    print(f"interact: {line}", file=sys.stderr, flush=True)


def _auto_rate(cfg, n: int, quiet: bool) -> dict[str, Any]:
    """``--rate auto``: measure this machine's tick, pick the rate; what was measured and
    chosen goes in the recording."""
    from interact.rate import auto_rate, measure_tick_cost

    cost = measure_tick_cost(cfg, n)
    hz = auto_rate(cost)
    if not quiet:
        _say(f"--rate auto: {hz:.0f} Hz (a tick costs {cost.p99_us:.0f} us p99 here)")
    return {"asked": "auto", "rate_hz": hz, "tick_cost": cost.as_dict()}
