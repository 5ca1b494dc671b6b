"""A keyframe set at a glance (paper §5.3): every keyframe drawn as a small pose thumbnail.

What an animator reviews first, before running anything: one row per 1-D animation (its
name, behaviour, the dimension it runs along and its fixed coordinates), grouped under the
behaviours B, one thumbnail per keyframe labelled with its coordinate along the line. Each
pose is shown as the renderer would display it at that point of Q: in S_r, tilted by the
keyframe's (Θx, Θz), heading forward, standing on the floor (lowest joint on the floor), seen
from the side for lines along forward dimensions and from the front for sideways ones.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from common import rotations as rot
from common.errors import UserError
from render.camera import Camera
from render.snapshot import SceneBuilder, Snapshot
from sim.keyframes import Animation, Keyframe, KeyframeSet
from sim.skeleton import forward_kinematics

TILE = (150, 190)  # px, one thumbnail
HEADER_W = 230  # px, the row's label column
GROUP_H = 34  # px, a behaviour's title bar
LABEL_H = 34  # px under each thumbnail
VIEW_DISTANCE = 3.4  # m: one scale for every thumbnail, so poses compare
BACKGROUND = (24, 26, 31)
TEXT = (225, 228, 235)
DIM_TEXT = (150, 156, 168)
ACCENT = (240, 190, 90)


def body_orientation(kset: KeyframeSet, coords: np.ndarray) -> np.ndarray:
    """The rigid body's world orientation (4,) at a point of Q: heading forward, tilted
    by Θz (forward lean, about x) after Θx (lean to the left, about -z); identity for a set
    without those dimensions. Exact on the keyframe lines, where one of them is zero."""
    names = [d.name for d in kset.dims]
    tx = coords[names.index("theta_x")] if "theta_x" in names else 0.0
    tz = coords[names.index("theta_z")] if "theta_z" in names else 0.0
    qx = rot.from_axis_angle(np.array([1.0, 0.0, 0.0]), np.array(tz))
    qz = rot.from_axis_angle(np.array([0.0, 0.0, 1.0]), np.array(-tx))
    return rot.mul(qx, qz)


def grounded(kset: KeyframeSet, quats: np.ndarray, body: np.ndarray) -> np.ndarray:
    """The body's position that puts the lowest joint (less its bone radius) on the floor."""
    skel = kset.skeleton
    joints = forward_kinematics(skel, quats[None])[0, :, :3, 3]
    y = rot.rotate(np.broadcast_to(body, (len(joints), 4)), joints)[:, 1] - skel.radius
    return np.array([0.0, -float(y.min()), 0.0])


def _lateral(kset: KeyframeSet, anim: Animation | None) -> bool:
    return anim is not None and kset.dims[anim.along].lateral


def _camera(lateral: bool, target: np.ndarray) -> Camera:
    return Camera(target=target, azimuth=math.radians(18.0 if lateral else 72.0),
                  elevation=math.radians(10.0), distance=VIEW_DISTANCE, fov_y=math.radians(36),
                  follow=False, auto_distance=False)


def _rows(kset: KeyframeSet) -> list[tuple[int, Animation | None, list[Keyframe]]]:
    """(behaviour, animation or None for single keyframes, keyframes), behaviour by
    behaviour in the set's order, animations in file order."""
    rows: list[tuple[int, Animation | None, list[Keyframe]]] = []
    for b in range(len(kset.behaviors)):
        rows += [(b, a, a.keys) for a in kset.animations if a.b == b]
        singles = [k for k in kset.singles if k.b == b]
        if singles:
            rows.append((b, None, singles))
    return rows


def _fixed(kset: KeyframeSet, anim: Animation) -> str:
    return ", ".join(f"{d.name} = {d.show(c)}" for i, (d, c)
                     in enumerate(zip(kset.dims, anim.anchor, strict=True)) if i != anim.along)


def _coords_label(kset: KeyframeSet, k: Keyframe, anim: Animation | None) -> list[str]:
    if anim is not None:
        d = kset.dims[anim.along]
        return [f"#{k.index}", f"{d.name} = {d.show(k.coords[anim.along])}"
                               + ("°" if d.unit == "deg" else "")]
    return [k.animation] + [", ".join(f"{d.name}={d.show(c)}" for d, c
                                      in zip(kset.dims, k.coords, strict=True))]


def render_sheet(kset: KeyframeSet, out: str | Path, samples: int = 4) -> Path:
    """Write the sheet of ``kset`` to ``out`` (PNG); returns the path."""
    from PIL import Image, ImageDraw, ImageFont

    from render.offscreen import Offscreen

    rows = _rows(kset)
    if not rows:
        raise UserError(f"{kset.path}: the set has no keyframes to show")
    cols = max(len(keys) for _, _, keys in rows)
    row_h = TILE[1] + LABEL_H
    groups = len({b for b, _, _ in rows})
    width = HEADER_W + cols * TILE[0]
    height = groups * GROUP_H + len(rows) * row_h
    sheet = Image.new("RGB", (width, height), BACKGROUND)
    draw = ImageDraw.Draw(sheet)
    big, small = ImageFont.load_default(size=15), ImageFont.load_default(size=12)
    builder = SceneBuilder(skeleton=kset.skeleton)
    y = 0
    last_b = None
    with Offscreen(TILE, samples=samples) as off:
        for b, anim, keys in rows:
            if b != last_b:
                n = sum(len(k) for bb, _, k in rows if bb == b)
                draw.rectangle([0, y, width, y + GROUP_H - 4], fill=(44, 48, 58))
                draw.text((10, y + 8), f"B = {kset.behaviors[b]}   ({n} keyframes)",
                          font=big, fill=ACCENT)
                y += GROUP_H
                last_b = b
            if anim is not None:
                head = [anim.name, f"along {kset.dims[anim.along].name}",
                        _fixed(kset, anim), f"{len(keys)} keyframes, "
                        f"{'smooth' if anim.smooth else 'linear'}"]
            else:
                head = ["single keyframes", f"{len(keys)} keyframes"]
            draw.text((10, y + 10), head[0], font=big, fill=TEXT)
            ty = y + 32
            for line in head[1:]:
                for part in _wrap(line, 32):
                    draw.text((10, ty), part, font=small, fill=DIM_TEXT)
                    ty += 16
            lateral = _lateral(kset, anim)
            for c, k in enumerate(keys):
                body = body_orientation(kset, k.coords)
                r = grounded(kset, k.quats, body)
                snap = Snapshot(t=0.0, r=r[None], quat=body[None], joint_quats=k.quats[None])
                scene = builder.build(snap, hud=[])
                image = off.render(scene, _camera(lateral, np.array([0.0, 0.55, 0.0])))
                x = HEADER_W + c * TILE[0]
                sheet.paste(Image.fromarray(image), (x, y))
                for i, line in enumerate(_coords_label(kset, k, anim)):
                    draw.text((x + 6, y + TILE[1] + 2 + 15 * i), line, font=small,
                              fill=TEXT if i else DIM_TEXT)
            y += row_h
    out = Path(out)
    try:
        sheet.save(out)
    except (OSError, ValueError) as exc:
        raise UserError(f"--out {out}: cannot write the sheet: {exc}") from None
    return out


def _wrap(text: str, width: int) -> list[str]:
    """``text`` cut at ", " into lines of at most about ``width`` characters."""
    lines: list[str] = []
    for part in text.split(", "):
        if lines and len(lines[-1]) + 2 + len(part) <= width:
            lines[-1] += ", " + part
        else:
            lines.append(part)
    return [line for line in lines if line]
