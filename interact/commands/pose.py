"""``interact pose``: the interpolated pose at a point of Q, or along a simulated trajectory:
the keyframe pose's joint rotations, or (``--positions``) the world positions of every point
of the displayed character after the display layers, exactly what the renderer draws."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from common.errors import UserError
from common.paths import atomic_output, check_not_input
from interact.commands.keyframes import add_keyframes_option


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "pose", help="interpolated poses at a point of Q or along a trajectory CSV",
        description="The keyframe set's interpolated pose (joint -> [w, x, y, z]) at a point "
        "of the keyframe space, or for every row of a trajectory CSV through the "
        "correspondence function (paper §5.2).")
    add_keyframes_option(p)
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--at", metavar="SPEC", help='"theta_x=DEG,theta_z=DEG,d_x=M,d_z=M,'
                      'b=NAME": coordinates in the units keyframes list prints (angles in '
                      'degrees); omitted ones take their defaults')
    what.add_argument("--trajectory", metavar="TRAJ.csv", help="a CSV of interact simulate "
                      "or interact replay")
    p.add_argument("--out", metavar="FILE.csv", help="with --trajectory: write t,id and "
                   "joint.w,joint.x,joint.y,joint.z per joint here (with --positions: "
                   "t,id,<point>_x,<point>_y,<point>_z per point and planted; FILE.json: JSON)")
    p.add_argument("--json", action="store_true", help="with --trajectory --positions: print "
                   "the positions as JSON instead of writing --out")
    p.add_argument("--positions", action="store_true", help="with --trajectory: the displayed "
                   "character's world positions (y up, metres) of every joint, heel, toe tip and "
                   "hand tip after the display layers, and which limbs are planted; prints the "
                   "floor, float and foot-slide figures")
    p.add_argument("--fps", type=float, metavar="FPS", help="with --positions: frames per second "
                   "(default: at every sample of the trajectory)")
    p.add_argument("--raw", action="store_true", help="with --positions: without the display "
                   "layers (the keyframe pose hung from the rigid body, as before them)")
    p.add_argument("--display", metavar="FILE", help="display layers config "
                   "(default: configs/display.toml)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from sim.interpolation import PoseSpace
    from sim.keyframes import load_keyframe_set

    if args.at is not None and (args.out or args.positions or args.json):
        raise UserError("--out, --positions and --json go with --trajectory; --at prints JSON")
    if args.trajectory is not None and not args.positions:
        for flag in ("json", "fps", "raw", "display"):
            if getattr(args, flag):
                raise UserError(f"--{flag} goes with --positions")
    if args.positions:
        return _positions(args)
    if args.trajectory is not None and not args.out:
        raise UserError("--trajectory needs --out POSES.csv")
    kset = load_keyframe_set(args.keyframes)
    space = PoseSpace(kset)
    if args.at is not None:
        q, b = parse_point(kset, args.at)
        pose = space.pose(q[None], b)[0]
        print(json.dumps({n: [round(float(v), 9) for v in qj]
                          for n, qj in zip(kset.skeleton.names, pose, strict=True)}))
        return 0
    from sim.correspondence import trajectory_poses
    from sim.trajectory import read_trajectory

    check_not_input(args.out, {"--trajectory": args.trajectory, "--keyframes": kset.path},
                    "--out")
    traj = read_trajectory(args.trajectory)
    poses = trajectory_poses(space, traj, args.trajectory)
    write_poses(Path(args.out), kset.skeleton.names, traj["t"], traj["id"], poses)
    print(f"wrote {args.out}: {len(poses)} poses of {len(np.unique(traj['id']))} character(s)")
    return 0


def _positions(args: argparse.Namespace) -> int:
    """The displayed character's points along a trajectory, through the renderer's own path
    (:func:`render.trajectory.posed` with :class:`render.snapshot.KeyframePoser`)."""
    from interact.trajectories import load_trajectory
    from render.snapshot import KeyframePoser
    from render.trajectory import posed
    from sim.pose_figures import pose_figures

    if args.json == bool(args.out):
        raise UserError("--positions needs --out FILE.csv (or FILE.json), or --json")
    if args.fps is not None and not (math.isfinite(args.fps) and 0.1 <= args.fps <= 1000.0):
        raise UserError(f"--fps {args.fps:g}: must be between 0.1 and 1000")
    traj = load_trajectory(args.trajectory)
    poser = KeyframePoser(args.keyframes, args.display, layers=not args.raw)
    times = traj.t if args.fps is None else traj.frame_times(args.fps)
    snaps = list(posed(traj, times, poser))
    poses = [s.pose for s in snaps]
    if any(p is None for p in poses):
        raise UserError(f"{args.trajectory}: no velocities, angles or behaviours to pose from")
    skel = poser.skeleton
    frames = _frames(times, traj.ids, poses)
    figures = pose_figures(
        skel, np.asarray(times, float), np.stack([p.points for p in poses]),
        np.stack([p.local for p in poses]),
        None if args.raw else np.stack([p.planted for p in poses]),
        np.array([s.state for s in snaps]),
        np.array([np.hypot(s.rdot[:, 0], s.rdot[:, 2]) for s in snaps]),
        np.array([np.linalg.norm(s.force, axis=1) for s in snaps]))
    if args.json:
        print(json.dumps(_as_json(skel, frames, traj.ids, figures)))
        return 0
    out = Path(args.out)
    if out.suffix.lower() == ".json":
        with atomic_output(out, "--out") as f:
            f.write(json.dumps(_as_json(skel, frames, traj.ids, figures)))
    else:
        write_positions(out, skel.point_names, frames)
    what = "without the display layers" if args.raw else "as displayed"
    print(f"wrote {args.out}: {len(times)} frames of {len(traj.ids)} character(s), {what}")
    for i, fig in zip(traj.ids, figures, strict=True):
        print(f"character {i}: {fig.line()}")
    return 0


def _frames(times: np.ndarray, ids: np.ndarray, poses: list) -> list[tuple]:
    """(t, id, points (P, 3), planted limb names) per frame and character, time first."""
    return [(float(t), int(i), p.points[k], p.planted_names(k))
            for t, p in zip(times, poses, strict=True) for k, i in enumerate(ids)]


def write_positions(path: Path, names: list[str], frames: list[tuple]) -> None:
    """The positions CSV: one row per (t, id), three columns per point, then ``planted``
    (the planted limbs' names joined by '+', empty when none)."""
    header = ["t", "id"] + [f"{n}_{c}" for n in names for c in "xyz"] + ["planted"]
    with atomic_output(path, "--out") as f:
        f.write(",".join(header) + "\n")
        for t, i, pts, planted in frames:
            f.write(f"{t:.4f},{i}," + ",".join(f"{v:.5f}" for v in pts.ravel().tolist())
                    + "," + "+".join(planted) + "\n")


def _as_json(skel, frames: list[tuple], ids: np.ndarray, figures: list) -> dict:
    from dataclasses import asdict

    return {"points": skel.point_names, "limbs": [lb.name for lb in skel.limbs],
            "frames": [{"t": round(t, 6), "id": i, "xyz": np.round(pts, 5).tolist(),
                        "planted": planted} for t, i, pts, planted in frames],
            "figures": {str(int(i)): asdict(f) for i, f in zip(ids, figures, strict=True)}}


def parse_point(kset, spec: str) -> tuple[np.ndarray, int]:
    """``"theta_x=6,d_z=0.5,b=stand_up"`` -> (q (D,), behaviour index). Values are in the
    set's own units, as ``keyframes list`` prints them (degrees for angles), never radians."""
    q = kset.hub.copy()
    b = 0
    if not spec.strip():
        raise UserError('--at "": give key=value pairs, e.g. --at "theta_z=0.3,b=walk" (the '
                        f"set's keys: {', '.join(x.name for x in kset.dims)}, b)")
    for item in spec.split(","):
        key, sep, value = item.strip().partition("=")
        if not sep:
            raise UserError(f"--at: {item!r} is not key=value")
        if key == "b":
            if value not in kset.behaviors:
                raise UserError(f"--at: b={value}: unknown behaviour "
                                f"(the set has {', '.join(kset.behaviors)})")
            b = kset.behaviors.index(value)
            continue
        try:
            d = kset.dim(key)
        except KeyError:
            raise UserError(f"--at: unknown coordinate {key!r} (the set's are "
                            f"{', '.join(x.name for x in kset.dims)}, b)") from None
        try:
            v = float(value)
        except ValueError:
            raise UserError(f"--at: {key}={value!r} is not a number") from None
        dim = kset.dims[d]
        lo, hi = dim.lo / dim.scale, dim.hi / dim.scale
        unit = "°" if dim.unit == "deg" else ""
        if not math.isfinite(v) or (not dim.periodic and not lo - 1e-6 <= v <= hi + 1e-6):
            raise UserError(f"--at: {key}={value} is outside [{lo:.6g}, {hi:.6g}]{unit}")
        q[d] = float(dim.wrap(v * dim.scale))
    return q, b


def write_poses(path: Path, joints: list[str], t: np.ndarray, ids: np.ndarray,
                poses: np.ndarray) -> None:
    header = ["t", "id"] + [f"{j}.{c}" for j in joints for c in "wxyz"]
    body = np.column_stack([t, ids, poses.reshape(len(poses), -1)])
    fmt = ["%.4f", "%d"] + ["%.6g"] * (body.shape[1] - 2)
    with atomic_output(path, "--out") as f:
        np.savetxt(f, body, fmt=fmt, delimiter=",", header=",".join(header), comments="")
