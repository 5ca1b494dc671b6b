"""Multidimensional keyframe sets (paper §5.1, §5.3): the file format, its loader and checks.

A set lives in one human-editable TOML file (``configs/keyframes/paper.toml`` is the
default). It declares

- the keyframe space Q: ``[dimension.NAME]`` tables (range, unit, periodic, default), in the
  order the coordinates are kept; the paper's Θx, Θz, Dx, Dz are ``theta_x``, ``theta_z``,
  ``d_x``, ``d_z``, and a set may add its own (an emotion's strength, §7);
- ``behaviors``: the values of the dimension B;
- ``[[animation]]``: one-dimensional keyframe animations (§5.3), each on a line of Q: the
  dimension it runs ``along``, the fixed values ``at`` of the others (default: each
  dimension's default), its behaviour ``b``, and ``[[animation.key]]`` keyframes at
  coordinates along the line, each with a ``[animation.key.pose]`` table of Euler angles in
  degrees per joint (Blender's XYZ order, see :func:`common.rotations.from_euler_xyz`);
  ``mirror = "other"`` makes an animation the left-right mirror image of another;
- ``[[keyframe]]``: single keyframes anywhere in Q (not on a line);
- ``[[import]] mapping = "FILE"``: glTF animation clips placed on lines (:mod:`sim.gltf_io`);
- ``[correspondence]``: the stride lengths of the correspondence function (§5.2).

Everything is validated on load; a mistake is refused with one line that names the file, the
animation and the keyframe. Interpolation is in :mod:`sim.interpolation`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common import rotations as rot
from common.configfile import CONFIG_DIR, Section, load_toml, resolve_config
from common.errors import ConfigError
from sim.skeleton import Skeleton, load_skeleton

DEFAULT_SET = "keyframes/paper.toml"
# Two keyframes closer than this (in each coordinate, internal units) are at the same point.
SAME_POINT = 1e-9
# Poses closer than this (radians, every joint) are the same pose.
SAME_POSE = math.radians(0.05)


@dataclass(frozen=True)
class Dimension:
    """One axis of Q. Internal units: radians for ``unit = "deg"`` or ``"rad"``, else as is."""

    name: str
    lo: float
    hi: float
    periodic: bool
    default: float
    unit: str  # "deg", "rad" or "": how the set file writes it
    lateral: bool  # measures toward the character's left: a mirror image negates it

    @property
    def span(self) -> float:
        return self.hi - self.lo

    def wrap(self, v: np.ndarray | float) -> np.ndarray:
        """Into [lo, hi) for a periodic dimension, clipped to [lo, hi] otherwise."""
        if self.periodic:
            return self.lo + np.mod(np.asarray(v, dtype=float) - self.lo, self.span)
        return np.clip(v, self.lo, self.hi)

    def distance(self, a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray:
        """|a - b|, the short way round for a periodic dimension."""
        d = np.abs(np.asarray(a, dtype=float) - b)
        return np.minimum(d, self.span - d) if self.periodic else d

    def mirror(self, v: float) -> float:
        if not self.lateral:
            return v
        return float(self.wrap(-v)) if self.periodic else -v

    @property
    def scale(self) -> float:
        """Internal units per file unit."""
        return math.pi / 180.0 if self.unit == "deg" else 1.0

    def show(self, v: float) -> str:
        """A coordinate as the file writes it."""
        return f"{v / self.scale:.6g}"


@dataclass
class Keyframe:
    """A pose at a point of Q. ``coords`` (D,) internal units; ``quats`` (J, 4) local."""

    animation: str
    index: int  # within its animation (or among the single keyframes)
    coords: np.ndarray
    b: int
    quats: np.ndarray

    def label(self, kset: KeyframeSet) -> str:
        where = ", ".join(
            f"{d.name} = {d.show(c)}" for d, c in zip(kset.dims, self.coords, strict=True)
        )
        return f"animation {self.animation!r} keyframe {self.index} ({where})"


@dataclass
class Animation:
    """A 1-D keyframe animation on a line of Q: its keys share every coordinate but ``along``."""

    name: str
    b: int
    along: int
    anchor: np.ndarray  # (D,) the line's fixed coordinates (the ``along`` entry is unused)
    smooth: bool  # C1 spline through the keys, else piecewise slerp
    keys: list[Keyframe]


@dataclass
class KeyframeSet:
    path: str
    skeleton: Skeleton
    dims: list[Dimension]
    behaviors: list[str]
    blend_time: float
    stride_front: float
    stride_side: float
    animations: list[Animation]
    singles: list[Keyframe]

    def dim(self, name: str) -> int:
        for i, d in enumerate(self.dims):
            if d.name == name:
                return i
        raise KeyError(name)

    def behavior(self, name: str) -> int:
        return self.behaviors.index(name)

    @property
    def hub(self) -> np.ndarray:
        """The point where every dimension has its default value (the neutral stance)."""
        return np.array([d.default for d in self.dims])

    @property
    def keyframes(self) -> list[Keyframe]:
        """Every keyframe of the set, animations first, in file order."""
        return [k for a in self.animations for k in a.keys] + list(self.singles)

    def animation(self, name: str) -> Animation:
        for a in self.animations:
            if a.name == name:
                return a
        raise KeyError(name)


def shipped_sets() -> list[str]:
    """Names of the keyframe sets shipped in configs/keyframes/ (``--keyframes NAME``)."""
    return sorted(p.stem for p in (CONFIG_DIR / "keyframes").glob("*.toml"))


def resolve_set(path: str | Path | None) -> Path:
    """A set file: ``path`` as given, else a shipped set by name (``paper``, or
    ``keyframes/paper.toml`` under configs/), else the default."""
    if path is None or Path(path).is_file():
        return resolve_config(path, DEFAULT_SET)
    name = Path(path)
    for cand in (CONFIG_DIR / "keyframes" / f"{name.name}.toml", CONFIG_DIR / name):
        if not name.is_absolute() and len(name.parts) <= 2 and cand.is_file():
            return cand
    raise ConfigError(f"{path}: no such keyframe set file (shipped sets: "
                      f"{', '.join(shipped_sets())})")


def load_keyframe_set(path: str | Path | None = None, skeleton: Skeleton | None = None
                      ) -> KeyframeSet:
    """Read and check a keyframe set (``configs/keyframes/paper.toml`` by default)."""
    p = resolve_set(path)
    root = load_toml(p)
    if skeleton is None:
        skeleton = load_skeleton(_relative(p, root.str("skeleton", "skeleton.toml")))
    else:
        root.str("skeleton", "")
    dims = _dimensions(root)
    behaviors = _behaviors(root)
    blend_time = root.float("blend_time", 0.3, min=0.0)
    corr = root.table("correspondence")
    stride_front = corr.float("stride_front", 1.0, min=0.0, min_exclusive=True)
    stride_side = corr.float("stride_side", 0.5, min=0.0, min_exclusive=True)
    corr.check_unknown()
    kset = KeyframeSet(str(p), skeleton, dims, behaviors, blend_time, stride_front,
                       stride_side, [], [])
    for sec in root.tables("animation"):
        kset.animations.append(_animation(kset, sec))
    for i, sec in enumerate(root.tables("keyframe")):
        kset.singles.append(_single(kset, sec, i))
    imports = root.tables("import")
    root.check_unknown()
    if imports:
        from sim.gltf_io import import_clips  # pygltflib only for sets that use glTF

        for sec in imports:
            mapping = _relative(p, sec.str("mapping"))
            sec.check_unknown()
            kset.animations.extend(import_clips(kset, mapping))
    _check_points(kset)
    return kset


def _relative(base: Path, name: str) -> Path:
    """A file named in a set: next to the set first, then under configs/."""
    for cand in (base.parent / name, CONFIG_DIR / name):
        if cand.is_file():
            return cand
    return base.parent / name


def _dimensions(root: Section) -> list[Dimension]:
    table = root.table("dimension", required=True)
    dims = []
    for name in list(table.keys()):
        sec = table.table(name)
        unit = sec.str("unit", "", choices=("", "deg", "rad"))
        scale = math.pi / 180.0 if unit == "deg" else 1.0
        lo, hi = (v * scale for v in sec.vector("range", 2))
        if not hi > lo:
            raise sec.error("range", "must be [low, high] with low < high")
        periodic = sec.bool("periodic", False)
        default = sec.float("default", 0.0 if lo <= 0.0 <= hi else lo / scale) * scale
        if not lo <= default <= hi:
            raise sec.error("default", "must lie in the range")
        dims.append(Dimension(name, lo, hi, periodic, default, unit, sec.bool("lateral", False)))
        sec.check_unknown()
    if not dims:
        raise ConfigError(f"{root.origin}: [dimension]: declare at least one dimension")
    return dims


def _behaviors(root: Section) -> list[str]:
    value = root._get("behaviors", ["default"])  # a list of strings: no typed getter for it
    if (not isinstance(value, list) or not value
            or not all(isinstance(v, str) and v for v in value) or len(set(value)) != len(value)):
        raise root.error("behaviors", "must be a list of distinct names")
    return list(value)


def _coord(kset: KeyframeSet, d: int, value: object, where: str) -> float:
    dim = kset.dims[d]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{where}: {dim.name} = {value!r}: must be a number")
    v = float(value) * dim.scale
    if not dim.lo - SAME_POINT <= v <= dim.hi + SAME_POINT:
        raise ConfigError(
            f"{where}: {dim.name} = {value!r} is outside the declared range "
            f"[{dim.show(dim.lo)}, {dim.show(dim.hi)}]"
        )
    return v


def _anchor(kset: KeyframeSet, sec: Section, where: str) -> np.ndarray:
    anchor = kset.hub.copy()
    if sec.has("at"):
        fixed = sec.table("at")
        for name in fixed.keys():
            d = _dim_named(kset, name, where, "at.")
            anchor[d] = _coord(kset, d, fixed.data[name], where)
    return anchor


def _behavior(kset: KeyframeSet, sec: Section, where: str) -> int:
    name = sec.str("b", kset.behaviors[0])
    if name not in kset.behaviors:
        raise ConfigError(f"{where}: b = {name!r}: unknown behaviour "
                          f"(declared: {', '.join(kset.behaviors)})")
    return kset.behaviors.index(name)


def _pose(kset: KeyframeSet, sec: Section, where: str) -> np.ndarray:
    """(J, 4) local rotations from a table joint -> [x, y, z] Euler degrees."""
    skel = kset.skeleton
    euler = np.zeros((skel.n_joints, 3))
    pose = sec.table("pose")
    for joint in pose.keys():
        try:
            j = skel.index(joint)
        except KeyError:
            raise ConfigError(f"{where}: unknown joint {joint!r} "
                              f"(the skeleton {skel.source} has {', '.join(skel.names)})") from None
        value = pose.data[joint]
        if (not isinstance(value, list) or len(value) != 3
                or not all(isinstance(v, int | float) and not isinstance(v, bool)
                           and math.isfinite(v) for v in value)):
            raise ConfigError(f"{where}: {joint} = {value!r}: must be [x, y, z] Euler degrees")
        euler[j] = value
    return rot.from_euler_xyz(euler)


def _animation(kset: KeyframeSet, sec: Section) -> Animation:
    name = sec.str("name")
    where = f"{kset.path}: animation {name!r}"
    if any(a.name == name for a in kset.animations):
        raise ConfigError(f"{where}: an animation of this name is already defined")
    if sec.has("mirror"):
        return _mirrored(kset, sec, name, where)
    along_name = sec.str("along")
    along = _dim_named(kset, along_name, where, "along = ")
    b = _behavior(kset, sec, where)
    anchor = _anchor(kset, sec, where)
    smooth = sec.str("interpolation", "smooth", choices=("smooth", "linear")) == "smooth"
    keys = []
    for i, ks in enumerate(sec.tables("key")):
        kwhere = f"{where} keyframe {i}"
        if not ks.has("at"):
            raise ConfigError(f"{kwhere}: required key 'at' (its {along_name}) is missing")
        coords = anchor.copy()
        coords[along] = _coord(kset, along, ks.data["at"], kwhere)
        ks.float("at")
        kwhere = f"{where} keyframe {i} ({along_name} = {ks.data['at']})"
        keys.append(Keyframe(name, i, coords, b, _pose(kset, ks, kwhere)))
        ks.check_unknown()
    if not keys:
        raise ConfigError(f"{where}: has no [[animation.key]] keyframes")
    sec.check_unknown()
    return Animation(name, b, along, anchor, smooth, keys)


def _mirrored(kset: KeyframeSet, sec: Section, name: str, where: str) -> Animation:
    """The left-right mirror image of an earlier animation (lateral coordinates negated)."""
    src_name = sec.str("mirror")
    try:
        src = kset.animation(src_name)
    except KeyError:
        raise ConfigError(f"{where}: mirror = {src_name!r}: no earlier animation of that name"
                          ) from None
    perm, sign = mirror_map(kset.skeleton)
    anchor = np.array([d.mirror(v) for d, v in zip(kset.dims, src.anchor, strict=True)])
    if sec.has("at"):  # the mirror image placed elsewhere (the walk's other stride phase)
        fixed = sec.table("at")
        for dname in fixed.keys():
            d = _dim_named(kset, dname, where, "at.")
            anchor[d] = _coord(kset, d, fixed.data[dname], where)
    sec.check_unknown()
    keys = []
    for k in src.keys:
        coords = anchor.copy()
        coords[src.along] = kset.dims[src.along].mirror(k.coords[src.along])
        keys.append(Keyframe(name, k.index, coords, k.b, k.quats[perm] * sign))
    return Animation(name, src.b, src.along, anchor, src.smooth, keys)


def _dim_named(kset: KeyframeSet, name: str, where: str, prefix: str = "") -> int:
    try:
        return kset.dim(name)
    except KeyError:
        raise ConfigError(f"{where}: {prefix}{name}: unknown dimension "
                          f"(declared: {', '.join(x.name for x in kset.dims)})") from None


def mirror_map(skel: Skeleton) -> tuple[np.ndarray, np.ndarray]:
    """Joint permutation (``_l`` <-> ``_r``) and quaternion sign flip of the mirror x -> -x."""
    perm = np.arange(skel.n_joints)
    for j, n in enumerate(skel.names):
        for a, b in (("_l", "_r"), ("_r", "_l")):
            if n.endswith(a) and n[: -len(a)] + b in skel.names:
                perm[j] = skel.index(n[: -len(a)] + b)
    return perm, np.array([1.0, 1.0, -1.0, -1.0])


def _single(kset: KeyframeSet, sec: Section, i: int) -> Keyframe:
    name = sec.str("name", f"keyframe{i}")
    where = f"{kset.path}: keyframe {name!r}"
    b = _behavior(kset, sec, where)
    if not sec.has("at"):
        raise ConfigError(f"{where}: required table 'at' (its coordinates) is missing")
    coords = _anchor(kset, sec, where)
    where = f"{kset.path}: keyframe {name!r} (" + ", ".join(
        f"{d.name} = {d.show(c)}" for d, c in zip(kset.dims, coords, strict=True)) + ")"
    pose = _pose(kset, sec, where)
    sec.check_unknown()
    return Keyframe(name, 0, coords, b, pose)


def _check_points(kset: KeyframeSet) -> None:
    """Refuse two keyframes at the same point of Q with different poses."""
    seen: dict[tuple, Keyframe] = {}
    for k in kset.keyframes:
        wrapped = [float(d.wrap(c)) for d, c in zip(kset.dims, k.coords, strict=True)]
        key = (k.b,) + tuple(round(c / SAME_POINT / 1e3) for c in wrapped)
        other = seen.get(key)
        if other is None:
            seen[key] = k
            continue
        diff = rot.angle_between(other.quats, k.quats)
        if diff.max() > SAME_POSE:
            j = int(diff.argmax())
            raise ConfigError(
                f"{kset.path}: {k.label(kset)}: same point as {other.label(kset)} with a "
                f"different pose ({kset.skeleton.names[j]} differs by "
                f"{math.degrees(diff[j]):.1f} degrees)"
            )
