"""``interact export``: a reaction as animation for Blender or mocap tools, or a recording as
CSV files.

    interact export gltf TRAJ.csv|FILE.mcap [--character I] --out reaction.glb
    interact export bvh  TRAJ.csv|FILE.mcap [--character I] --out reaction.bvh
    interact export FILE.mcap --csv DIR
"""

from __future__ import annotations

import argparse

from common.errors import UserError
from common.paths import check_not_input
from common.progress import Progress
from interact.commands import add_damaged_option
from interact.commands.keyframes import add_keyframes_option

FORMATS = ("gltf", "bvh")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export", help="a reaction as glTF/BVH animation, or a recording as CSV files",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=__doc__ + "\nglTF: the displayed character (its skeleton as a skin, "
        "the rigid body's motion on the 'body' node, every joint's rotation), one animation "
        "clip per character, for Blender (File > Import > glTF 2.0) and any glTF viewer; "
        "`interact keyframes import` reads the clips back with a mapping file. BVH: one "
        "character (--character, default the first), metres, y up.")
    p.add_argument("what", metavar="gltf|bvh|FILE.mcap", help="the format, or (with --csv) "
                   "the recording")
    p.add_argument("file", nargs="?", metavar="TRAJ.csv|FILE.mcap",
                   help="the trajectory (interact simulate/replay) or recording to export")
    p.add_argument("--out", metavar="FILE", help="gltf/bvh: write here (.glb or .gltf; .bvh)")
    p.add_argument("--character", type=int, metavar="I", help="only character I "
                   "(its id in the file; BVH default: the first)")
    p.add_argument("--fps", type=float, default=30.0,
                   help="frames per second of the clip (default 30)")
    add_keyframes_option(p)
    p.add_argument("--csv", metavar="DIR", help="a recording's channels as CSV files here")
    add_damaged_option(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar or lines")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.what not in FORMATS:
        return _csv(args)
    if args.csv:
        raise UserError("--csv goes with a recording: interact export FILE.mcap --csv DIR")
    if not args.file or not args.out:
        raise UserError(f"usage: interact export {args.what} TRAJ.csv|FILE.mcap --out FILE")
    check_not_input(args.out, {"FILE": args.file}, "--out")
    if not 1.0 <= args.fps <= 1000.0:
        raise UserError(f"--fps {args.fps:g}: must be between 1 and 1000")
    from interact.trajectories import load_trajectory
    from render.trajectory import displayed_clips
    from sim.keyframes import load_keyframe_set

    if args.what == "gltf":
        from sim.gltf_io import gltf_path

        gltf_path(args.out)  # a wrong name fails now, not after the posing
    traj = load_trajectory(args.file, args.allow_damaged)
    skel = load_keyframe_set(args.keyframes).skeleton
    ids = [args.character] if args.character is not None else None
    if args.what == "bvh" and ids is None:
        ids = [int(traj.ids[0])]
    bar = Progress(None, "export", unit="frames", quiet=args.quiet)

    def progress(done: int, total: int) -> None:
        bar.total = total
        bar.set(done)

    clips = displayed_clips(traj, args.fps, args.keyframes, ids, progress=progress)
    bar.close()
    if args.what == "gltf":
        from sim.gltf_io import write_gltf

        out = write_gltf(skel, clips, args.out)
    else:
        from sim.bvh_io import write_bvh

        out = write_bvh(skel, clips[0], args.out)
    frames = clips[0].frames
    print(f"wrote {out}: {len(clips)} character(s), {skel.n_joints} joints, {frames} frames "
          f"at {args.fps:g} fps ({clips[0].duration:.2f} s)")
    return 0


def _csv(args: argparse.Namespace) -> int:
    from interact.export import export_csv
    from interact.recorder import read_recording

    if args.file is not None or not args.csv:
        raise UserError("usage: interact export FILE.mcap --csv DIR, or "
                        "interact export gltf|bvh FILE --out OUT")
    rec = read_recording(args.what)
    rec.check_intact(args.allow_damaged)
    for path, rows in export_csv(rec, args.csv):
        print(f"{path}: {rows} rows")
    if rec.truncated:
        print(f"note: {args.what} was cut short (no clean close); exported what it holds")
    return 0
