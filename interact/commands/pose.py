"""``interact pose``: the interpolated pose at a point of Q, or along a simulated trajectory."""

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
    p.add_argument("--out", metavar="POSES.csv", help="with --trajectory: write t,id and "
                   "joint.w,joint.x,joint.y,joint.z per joint here")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from sim.interpolation import PoseSpace
    from sim.keyframes import load_keyframe_set

    if args.trajectory is not None and not args.out:
        raise UserError("--trajectory needs --out POSES.csv")
    if args.at is not None and args.out:
        raise UserError("--out goes with --trajectory; --at prints JSON")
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
