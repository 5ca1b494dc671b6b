"""``interact replay``: a recorded session or a CSV force log, fed into a fresh world."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from interact.commands import add_damaged_option, check_number
from interact.commands.run import (
    add_session_arguments,
    finish,
    foxglove_address,
    status_printer,
)

MAX_SPEED = 1000.0  # x real time: beyond it a 1 ms step is paced below a microsecond

DESCRIPTION = """\
Re-feed recorded device samples at their recorded times into a fresh world, on the
simulated clock (at real time, --speed X, or --as-fast-as-possible). FILE is an MCAP
recording of 'interact run' (its config, characters and device routes come from the file;
the replay reproduces it exactly) or a CSV force log: a header with t and fx,fy,fz, optional
tx,ty,tz and an application point px,py,pz, in the world frame of 'interact simulate' unless
--frame/--point-frame say otherwise; each row is held until the next. A row that cannot be
read is reported with its line number and nothing is replayed."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="replay a recording or a CSV force log",
                       description=DESCRIPTION, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("file", metavar="FILE", help="FILE.mcap (ours) or FILE.csv (a force log)")
    speed = p.add_mutually_exclusive_group()
    speed.add_argument("--speed", type=float, default=1.0, metavar="X",
                       help=f"X times real time (default 1, at most {MAX_SPEED:g}; "
                            "--as-fast-as-possible for no pacing)")
    speed.add_argument("--as-fast-as-possible", action="store_true",
                       help="no pacing: as fast as the machine steps (prints the speed)")
    p.add_argument("--out", metavar="TRAJ.csv", help="write the trajectory CSV "
                                                     "(the columns of 'interact simulate')")
    add_session_arguments(p)
    add_damaged_option(p)
    csv = p.add_argument_group("CSV force logs")
    csv.add_argument("--config", help="simulation config TOML (default: configs/paper.toml)")
    csv.add_argument("--characters", type=int, default=1, metavar="N",
                     help="characters in the world (default 1)")
    csv.add_argument("--character", type=int, default=0, metavar="I",
                     help="the character pushed (default 0)")
    csv.add_argument("--columns", default="", metavar="OURS=THEIRS,...",
                     help="column names, e.g. t=time,fx=Fx,fy=Fy,fz=Fz")
    csv.add_argument("--units", default="", metavar="Q=UNIT,...",
                     help="time=s|ms|us|ns, force=N|kN|mN|lbf|kgf|gf, torque=Nm|Nmm|kNm|lbfin,"
                          " length=m|cm|mm|in")
    csv.add_argument("--frame", default="world", choices=("world", "body", "heading"),
                     help="frame of the force vectors (default world)")
    csv.add_argument("--point-frame", default="world", choices=("world", "body"),
                     help="frame of px,py,pz (default world: attached to the body where it "
                          "is when the row applies)")
    csv.add_argument("--point", default="", metavar="h=M,pos_deg=D | X,Y,Z",
                     help="where the force acts when the log has no px,py,pz (default: the "
                          "centre of mass)")
    csv.add_argument("--t0", default="file", choices=("file", "first"),
                     help="'first' shifts time so the first row is at 0")
    csv.add_argument("--tail", type=float, default=5.0, metavar="S",
                     help="seconds simulated after the last row (default 5)")
    p.set_defaults(func=run)


def _route(args: argparse.Namespace):
    from common.errors import UserError
    from interact.forcelog import parse_pairs
    from interact.router import Route

    data: dict[str, object] = {"character": args.character, "hold_s": 0.0}
    if args.point:
        if "=" in args.point:
            data.update(parse_pairs(args.point, "--point"))
        else:
            data["point"] = args.point
    try:
        return Route.from_mapping(data, "--point", args.characters)
    except UserError as exc:
        raise UserError(str(exc).replace("--point: character", "--character")) from None


def _is_mcap(path: Path) -> bool:
    try:
        with path.open("rb") as f:
            return f.read(8) == b"\x89MCAP0\r\n"
    except OSError:
        return False


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from common.errors import UserError
    from common.paths import check_not_input, check_writable
    from interact.forcelog import CsvOptions, parse_pairs
    from interact.frontend import display_available, run_windowed
    from interact.replay import plan_from_csv, plan_from_mcap
    from interact.session import run_session
    from interact.session_config import SessionOptions, load_session_config

    path = Path(args.file)
    if not path.is_file():
        raise UserError(f"{path}: no such file")
    if not args.as_fast_as_possible:
        check_number("--speed", args.speed, above=0, at_most=MAX_SPEED)
    check_number("--duration", args.duration, above=0)
    check_number("--tail", args.tail, at_least=0)
    check_not_input(args.record, {"FILE": path, "--out": args.out}, "--record")
    check_not_input(args.out, {"FILE": path}, "--out")
    if args.record:
        check_writable(args.record, "--record")
    if _is_mcap(path):
        plan = plan_from_mcap(path, args.allow_damaged)
    else:
        if args.characters < 1:
            raise UserError(f"--characters {args.characters}: must be at least 1")
        cfg, _, _ = load_session_config(args.config)
        opts = CsvOptions(columns=parse_pairs(args.columns, "--columns"),
                          units=parse_pairs(args.units, "--units"), frame=args.frame,
                          point_frame=args.point_frame, route=_route(args), t0=args.t0)
        plan = plan_from_csv(path, cfg, args.characters, opts, tail_s=args.tail,
                             until_s=args.duration)
    duration = args.duration if args.duration is not None else plan.default_duration
    ticks = plan.ticks
    if args.duration is not None:
        ticks = round(args.duration / plan.cfg.world.dt)
    opts = SessionOptions(
        sim=plan.cfg, n_characters=plan.n_characters, devices=plan.devices, clock="sim",
        speed=None if args.as_fast_as_possible else args.speed,
        duration=duration if ticks is None else None, max_ticks=ticks, record=args.record,
        commands_at=plan.commands_at, trajectory_out=args.out, source=plan.source,
        foxglove=foxglove_address(args), argv=sys.argv[1:])
    if not args.headless and display_available() and not args.as_fast_as_possible:
        return finish(run_windowed(opts, live=False, keyframes=args.keyframes,
                                   overlay=args.overlay), args.quiet)
    check = StateCheck(plan.recording) if plan.recording is not None else None
    feedback = FeedbackCheck(plan.recording) if plan.recording is not None else None
    bar, on_status = None, status_printer(args.quiet)
    if args.as_fast_as_possible:  # no pacing: the loop rate says nothing, the speed does
        total = ticks * plan.cfg.world.dt if ticks is not None else duration
        bar, on_status = speed_progress(total, args.quiet)
    result = run_session(opts, on_status=on_status,
                         on_sample=check.add if check else None,
                         on_tick=feedback.tick if feedback and feedback.ref else None)
    if bar is not None:
        sim_s = result.sim_time if result else 0.0
        bar.close(_speed(sim_s, bar.elapsed_s), done=round(sim_s))
    code = finish(result, args.quiet)
    if check is not None and not args.quiet and check.compared:
        print(f"replayed state vs recorded: {check.compared} samples compared, max |dr| "
              f"{check.max_dr:.3g} m, max |dtheta| {np.degrees(check.max_dtheta):.3g} deg")
    if feedback is not None and not args.quiet and feedback.compared:
        print(f"recomputed handle forces vs recorded: {feedback.compared} commands compared, "
              f"max |dF| {feedback.max_df:.3g} N")
    if args.out and code == 0 and not args.quiet:
        print(f"wrote {args.out}")
    return code


def _speed(sim_s: float, wall_s: float) -> str:
    return f"{sim_s / max(wall_s, 1e-9):.1f}x real time"


def speed_progress(total_s: float | None, quiet: bool):
    """A progress bar over the simulated seconds, with the replay's speed (× real time)."""
    from common.progress import Progress

    bar = Progress(round(total_s) if total_s else None, "replay", unit="s simulated",
                   quiet=quiet)

    def show(s: dict[str, Any]) -> None:
        bar.set(round(s["sim_time"]), note=_speed(s["sim_time"], bar.elapsed_s))

    return bar, show


class StateCheck:
    """Compares the replay's state with the recording's /characters/state, sample by sample
    (same simulated time), so a user sees at once whether the replay reproduced it."""

    def __init__(self, recording) -> None:
        import numpy as np

        from interact.channels import state

        msgs = recording.topic(state.CHANNEL.topic)
        self.ref: dict[int, tuple[np.ndarray, np.ndarray]] = {
            round(m["sim_time"] * 1e6): (r, th) for m, r, th in
            zip(msgs, state.column(msgs, "r", float), state.column(msgs, "theta", float),
                strict=True)}
        self.compared = 0
        self.max_dr = 0.0
        self.max_dtheta = 0.0

    def add(self, state, _applied) -> None:
        import numpy as np

        ref = self.ref.get(round(state.time * 1e6))
        if ref is None:
            return
        self.compared += 1
        self.max_dr = max(self.max_dr, float(np.abs(state.r - ref[0]).max()))
        self.max_dtheta = max(self.max_dtheta, float(np.abs(state.theta - ref[1]).max()))


class FeedbackCheck:
    """Compares the force commands the replay recomputes for its handles with the recorded
    /forces/feedback, tick by tick (the handle samples are replayed; the forces are not)."""

    def __init__(self, recording) -> None:
        from interact.channels import feedback

        self.ref = {(m["tick"], m["device"]): m["force"]
                    for m in recording.topic(feedback.CHANNEL.topic)}
        self.compared = 0
        self.max_df = 0.0

    def tick(self, session) -> None:
        tick = session.tick - 1  # the tick that just ran
        for h, i in enumerate(session.coupled):
            ref = self.ref.get((tick, i))
            if ref is None:
                continue
            self.compared += 1
            df = max(abs(a - b) for a, b in zip(session.feedback[h].tolist(), ref, strict=True))
            self.max_df = max(self.max_df, df)
