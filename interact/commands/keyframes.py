"""``interact keyframes list|import``: inspect a keyframe set; turn glTF clips into a set."""

from __future__ import annotations

import argparse
import json
import math

from common.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("keyframes", help="inspect keyframe sets, import glTF clips",
                       description=__doc__.splitlines()[0])
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    ls = actions.add_parser("list", help="every keyframe of a set with its coordinates in Q",
                            description="Every keyframe of a set: its animation, coordinates "
                            "in Q (angles in radians in --json) and its pose.")
    ls.add_argument("--set", metavar="FILE", help="keyframe set TOML "
                    "(default: configs/keyframes/paper.toml)")
    ls.add_argument("--json", action="store_true", help="a JSON list with the poses as "
                    "joint -> [w, x, y, z]")
    ls.set_defaults(func=_list)
    imp = actions.add_parser(
        "import", help="read glTF animation clips into a keyframe set TOML",
        description="Place the clips of a glTF 2.0 file on lines of Q as a mapping file says "
        "(clip -> animation, behaviour, dimension, range) and write them as an editable set.")
    imp.add_argument("mapping", metavar="MAPPING.toml", help="the mapping file (it names the "
                     "glTF file)")
    imp.add_argument("--set", metavar="FILE", help="the set whose dimensions, behaviours and "
                     "skeleton the clips are placed in (default: the paper set)")
    imp.add_argument("--out", metavar="SET.toml", required=True, help="write the set here")
    imp.set_defaults(func=_import)


def _list(args: argparse.Namespace) -> int:
    from sim.keyframes import load_keyframe_set

    kset = load_keyframe_set(args.set)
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


def _import(args: argparse.Namespace) -> int:
    from sim.gltf_io import import_clips, write_set_toml
    from sim.keyframes import load_keyframe_set

    kset = load_keyframe_set(args.set)
    animations = import_clips(kset, args.mapping)
    if not animations:
        raise UserError(f"{args.mapping}: no clips mapped")
    write_set_toml(kset, animations, args.out)
    n = sum(len(a.keys) for a in animations)
    print(f"wrote {args.out}: {len(animations)} animations, {n} keyframes")
    return 0
