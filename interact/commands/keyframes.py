"""``interact keyframes list|sheet|plot|import``: inspect a keyframe set (as text, as pose
thumbnails, as Figure 8 with a reaction's path), turn glTF clips into a set."""

from __future__ import annotations

import argparse
import json
import math

from common.errors import UserError
from interact.commands import add_damaged_option


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("keyframes", help="inspect keyframe sets, import glTF clips",
                       description=" ".join(__doc__.split()))
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    ls = actions.add_parser("list", help="every keyframe of a set with its coordinates in Q",
                            description="Every keyframe of a set: its animation, coordinates "
                            "in Q (angles in radians in --json) and its pose.")
    add_keyframes_option(ls)
    ls.add_argument("--json", action="store_true", help="a JSON list with the poses as "
                    "joint -> [w, x, y, z]")
    ls.set_defaults(func=_list)
    sheet = actions.add_parser(
        "sheet", help="every keyframe as a labelled pose thumbnail (PNG)",
        description="Every keyframe of a set drawn as a small pose thumbnail, one row per "
        "animation, grouped by behaviour, labelled with its coordinates in Q: what an "
        "animator reviews first.")
    add_keyframes_option(sheet)
    sheet.add_argument("--out", metavar="SHEET.png", required=True, help="write the PNG here")
    sheet.set_defaults(func=_sheet)
    plot = actions.add_parser(
        "plot", help="Figure 8 for a set: its keyframes in Q, a reaction's path over them",
        description="The paper's Figure 8 for a set: its animations as lines of keyframes in "
        "the (theta_x, theta_z) and (d_x, d_z) planes for each behaviour; with --trajectory, "
        "each character's path through Q (the correspondence function, coloured by time) "
        "drawn over them.")
    add_keyframes_option(plot)
    plot.add_argument("--trajectory", metavar="TRAJ.csv|FILE.mcap",
                      help="a trajectory CSV (interact simulate/replay) or a recording")
    plot.add_argument("--out", metavar="Q.png", required=True, help="write the figure here "
                      "(.png, .svg, .pdf)")
    add_damaged_option(plot)
    plot.set_defaults(func=_plot)
    imp = actions.add_parser(
        "import", help="read glTF animation clips into a keyframe set TOML",
        description="Place the clips of a glTF 2.0 file on lines of Q as a mapping file says "
        "(clip -> animation, behaviour, dimension, range) and write them as an editable set.")
    imp.add_argument("mapping", metavar="MAPPING.toml", help="the mapping file (it names the "
                     "glTF file)")
    add_keyframes_option(imp, "the set whose dimensions, behaviours and skeleton the clips "
                         "are placed in (default: the paper set)")
    imp.add_argument("--out", metavar="SET.toml", required=True, help="write the set here")
    imp.set_defaults(func=_import)


def add_keyframes_option(p: argparse.ArgumentParser, help: str | None = None) -> None:
    """``--keyframes FILE`` (the project's one name for a keyframe set; ``--set`` is kept as
    an alias) into ``args.keyframes``."""
    p.add_argument("--keyframes", "--set", dest="keyframes", metavar="FILE",
                   help=help or "keyframe set TOML (default: configs/keyframes/paper.toml)")


def _list(args: argparse.Namespace) -> int:
    from sim.keyframes import load_keyframe_set

    kset = load_keyframe_set(args.keyframes)
    names = kset.skeleton.names
    if args.json:
        out = []
        for k in kset.keyframes:
            item: dict[str, object] = {"animation": k.animation}
            for d, c in zip(kset.dims, k.coords, strict=True):
                item[d.name] = float(c)
            item["b"] = kset.behaviors[k.b]
            item["pose"] = {n: [round(float(v), 9) for v in q]
                            for n, q in zip(names, k.quats, strict=True)}
            out.append(item)
        print(json.dumps(out))
        return 0
    print(f"{kset.path}: {len(kset.animations)} animations, {len(kset.keyframes)} keyframes; "
          f"Q = {{{', '.join(d.name for d in kset.dims)}, b}}; "
          f"b in {{{', '.join(kset.behaviors)}}}")
    width = max(len(k.animation) for k in kset.keyframes)
    for k in kset.keyframes:
        moved = sum(1 for q in k.quats if abs(q[0]) < math.cos(math.radians(0.5) / 2))
        coords = "  ".join(f"{d.name}={d.show(c)}{'°' if d.unit == 'deg' else ''}"
                           for d, c in zip(kset.dims, k.coords, strict=True))
        print(f"{k.animation:<{width}}  {k.index:>2}  {kset.behaviors[k.b]:<14}  {coords}  "
              f"({moved} joints posed)")
    return 0


def _sheet(args: argparse.Namespace) -> int:
    from render.keyframe_sheet import render_sheet
    from sim.keyframes import load_keyframe_set

    kset = load_keyframe_set(args.keyframes)
    out = render_sheet(kset, args.out)
    print(f"wrote {out}: {len(kset.keyframes)} keyframes of {len(kset.animations)} "
          f"animations ({kset.path})")
    return 0


def _plot(args: argparse.Namespace) -> int:
    from render.keyframe_plot import plot_keyframes
    from sim.keyframes import load_keyframe_set

    kset = load_keyframe_set(args.keyframes)
    traj = None
    if args.trajectory:
        from interact.trajectories import load_trajectory

        traj = load_trajectory(args.trajectory, args.allow_damaged)
    out = plot_keyframes(kset, args.out, traj)
    print(f"wrote {out}" + (f" with the path of {len(traj.ids)} character(s) over "
                            f"{traj.duration:g} s" if traj is not None else ""))
    return 0


def _import(args: argparse.Namespace) -> int:
    from sim.gltf_io import import_clips, write_set_toml
    from sim.keyframes import load_keyframe_set

    kset = load_keyframe_set(args.keyframes)
    animations = import_clips(kset, args.mapping)
    if not animations:
        raise UserError(f"{args.mapping}: no clips mapped")
    write_set_toml(kset, animations, args.out)
    n = sum(len(a.keys) for a in animations)
    print(f"wrote {args.out}: {len(animations)} animations, {n} keyframes")
    return 0
