"""``interact render FILE``: a trajectory or a recording drawn headless to MP4 or PNG frames."""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from common.errors import UserError
from common.paths import check_not_input
from common.progress import Progress
from interact.commands import add_damaged_option
from interact.commands.keyframes import add_keyframes_option


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "render",
        help="render a trajectory CSV or a session recording to a video or PNG frames",
        description=(
            "Render a trajectory (the CSV of `interact simulate` / `interact replay`, or an "
            "MCAP recording of `interact run --record`) headless through EGL: "
            "--out VIDEO.mp4 for a video, --out DIR/ for numbered PNG "
            "frames, --sheet FILE.png for a contact sheet of key frames. --camera takes "
            "key=value pairs: azimuth, elevation (deg), distance (m), target (x:y:z), fov "
            "(deg), follow (0/1), e.g. azimuth=90,elevation=20."
        ),
    )
    p.add_argument("file", metavar="FILE", help="trajectory CSV or session recording (.mcap)")
    p.add_argument("--out", metavar="VIDEO.mp4|DIR/",
                   help="output video (.mp4 .mkv .mov .avi) or folder (default: FILE.mp4)")
    p.add_argument("--size", default="1280x720", metavar="WxH",
                   help="frame size in pixels (default 1280x720)")
    p.add_argument("--fps", type=float, default=60.0,
                   help="frames per second of the video (default 60)")
    p.add_argument("--speed", type=float, default=1.0, metavar="X",
                   help="playback speed, times real time (0.25: four times slower)")
    p.add_argument("--camera", metavar="SPEC", help="camera placement (see above)")
    p.add_argument("--samples", type=int, default=4, metavar="N",
                   help="multisample anti-aliasing samples (0: off, faster)")
    p.add_argument("--sheet", metavar="FILE.png", help="also write a contact sheet of key frames")
    add_keyframes_option(p)
    add_damaged_option(p)
    p.add_argument("--compare", metavar="B.toml", help="also pose the same rigid-body "
                   "motion with this keyframe set, side by side (left: --keyframes, right: "
                   "this)")
    p.add_argument("--rest-pose", action="store_true",
                   help="draw the rigid body in the skeleton's rest pose, without keyframes")
    p.add_argument("--overlay", action="store_true",
                   help="draw the physics over the pose: the body MuJoCo simulates, its "
                        "contacts with their normal forces, the centre of pressure in the "
                        "feet's region (files made before contacts were kept: the body only)")
    p.add_argument("--config", metavar="FILE.toml",
                   help="with --overlay: the simulation config whose body to draw (default: "
                        "a recording's own; for a CSV configs/paper.toml)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or lines")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from interact.trajectories import load_trajectory, trajectory_config
    from render.camera import parse_camera
    from render.offscreen import parse_size
    from render.overlay import PhysicsOverlay
    from render.snapshot import KeyframePoser, SplitPoser
    from render.trajectory import contact_sheet, render_trajectory, side_by_side
    from sim.keyframes import resolve_set

    size = parse_size(args.size)
    if not 1.0 <= args.fps <= 240.0:
        raise UserError(f"--fps {args.fps:g}: must be between 1 and 240")
    if not 0 <= args.samples <= 16:
        raise UserError(f"--samples {args.samples}: must be between 0 and 16")
    if not 0.01 <= args.speed <= 100.0:
        raise UserError(f"--speed {args.speed:g}: must be between 0.01 and 100")
    camera = parse_camera(args.camera)
    traj = load_trajectory(args.file, args.allow_damaged)
    if args.compare and args.rest_pose:
        raise UserError("--compare poses both sets; it does not go with --rest-pose")
    if args.config and not args.overlay:
        raise UserError("--config says whose body --overlay draws: add --overlay")
    overlay = PhysicsOverlay.of_config(trajectory_config(args.file, args.config), on=True) \
        if args.overlay else None
    out = Path(args.out) if args.out else Path(args.file).with_suffix(".mp4")
    check_not_input(out, {"FILE": args.file}, "--out")
    check_not_input(args.sheet, {"FILE": args.file}, "--sheet")
    if args.out and args.out.endswith(("/", os.sep)) and not out.is_dir():
        try:  # DIR/ says "a folder" even with a dot in its name
            out.mkdir(parents=True)
        except OSError as exc:
            raise UserError(f"--out {args.out}: cannot create the folder: {exc.strerror}"
                            ) from None
    start = time.perf_counter()
    bar = Progress(None, "render", unit="frames", quiet=args.quiet)

    def progress(done: int, total: int) -> None:
        bar.total = total
        bar.set(done)

    if args.compare:
        a, b = (resolve_set(f) for f in (args.keyframes, args.compare))
        traj = side_by_side(traj, 2, camera, notes=[f"left:  {Path(a).name}",
                                                    f"right: {Path(b).name}"])

    def poser() -> KeyframePoser | SplitPoser | None:
        if args.rest_pose:
            return None
        if args.compare:
            return SplitPoser([KeyframePoser(args.keyframes), KeyframePoser(args.compare)])
        return KeyframePoser(args.keyframes)

    n = render_trajectory(traj, out, size=size, fps=args.fps, camera=camera, speed=args.speed,
                          pose_fn=poser(), samples=args.samples, progress=progress,
                          overlay=overlay)
    bar.close()
    elapsed = time.perf_counter() - start
    shown = f"{len(traj.ids) // 2} character(s), two sets" if args.compare else \
        f"{len(traj.ids)} character(s)"
    print(f"wrote {n} frames ({size[0]}x{size[1]}, {args.fps:g} fps, {traj.duration:g} s of "
          f"{shown}) to {out} in {elapsed:.1f} s")
    if args.sheet:
        sheet = contact_sheet(traj, args.sheet, camera=parse_camera(args.camera),
                              pose_fn=poser(), overlay=overlay)
        print(f"wrote contact sheet {sheet}")
    return 0
