"""glTF 2.0 animation clips as keyframe animations (paper §5.3: animators keep their tools).

A *mapping file* (TOML) names a glTF file (``.glb`` or ``.gltf``, e.g. a Blender export) and
places each of its clips on a line of Q::

    gltf = "clips.glb"            # next to the mapping file
    [joints]                      # glTF node -> skeleton joint; a node named like a joint
    "mixamorig:Hips" = "pelvis"   # maps to it without an entry
    [[clip]]
    name = "Walk"                 # the glTF animation
    animation = "walk"            # its name in the set (default: the clip's)
    b = "walk_and_fall"
    along = "d_z"
    range = [0, 1]                # coordinates (the dimension's file units) of the clip's
                                  # first and last key times; key times map linearly between
    at = { theta_z = 0 }          # the line's fixed coordinates (default: the dimensions')

Every key time of a clip (the union over its rotation channels) becomes a keyframe. Poses are
retargeted by world rotation relative to the bind pose: joint j's rotation away from rest in
the skeleton's frame is ``W_j(t) W_j(rest)⁻¹`` (W: the mapped node's world rotation), and its
local rotation is that of its parent's inverse times its own, all measured in the frame of
the node above the rig's root (an armature), so glTF rigs with other bone rolls, extra
intermediate nodes or a turned armature give the same pose. glTF's axes are
the skeleton's (+y up, the character facing +z). Translations and scales are ignored: the
skeleton has fixed bone lengths and the physics moves the body.

A set includes a mapping with ``[[import]] mapping = "FILE"``; ``interact keyframes import``
writes the clips out as an editable TOML set instead.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from common import rotations as rot
from common.configfile import load_toml
from common.errors import ConfigError
from sim.keyframes import (
    Animation,
    Keyframe,
    KeyframeSet,
    _anchor,
    _behavior,
    _coord,
    _dim_named,
)

_COMPONENTS = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}
_DTYPES = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32,
           5126: np.float32}
_NORM = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}


def import_clips(kset: KeyframeSet, mapping: str | Path) -> list[Animation]:
    """The clips a mapping file places, as animations of ``kset`` (not added to it)."""
    import pygltflib

    mp = Path(mapping)
    root = load_toml(mp)
    gpath = mp.parent / root.str("gltf")
    try:
        gltf = pygltflib.GLTF2().load(str(gpath))
    except FileNotFoundError:
        raise ConfigError(f"{mp}: gltf = {gpath.name!r}: file not found") from None
    except Exception as exc:  # pygltflib raises whatever its parser hits
        raise ConfigError(f"{gpath}: not a readable glTF file ({exc})") from None
    if gltf is None:
        raise ConfigError(f"{gpath}: not a readable glTF file")
    reader = _Reader(gltf, gpath)
    nodes = {n.name: i for i, n in enumerate(gltf.nodes) if n.name}
    skel = kset.skeleton
    joint_node = {j: nodes[j] for j in skel.names if j in nodes}
    table = root.table("joints")
    for node_name in table.keys():
        joint = table.str(node_name)
        if node_name not in nodes:
            raise ConfigError(f"{mp}: [joints] {node_name!r}: no node of that name in {gpath}")
        if joint not in skel.names:
            raise ConfigError(f"{mp}: [joints] {node_name!r} = {joint!r}: not a joint of "
                              f"{skel.source}")
        joint_node[joint] = nodes[node_name]
    if not joint_node:
        raise ConfigError(f"{mp}: no glTF node maps to a joint of {skel.source} (add [joints])")
    clips = {a.name: a for a in gltf.animations or [] if a.name}
    out = []
    for sec in root.tables("clip"):
        name = sec.str("name")
        where = f"{mp}: clip {name!r}"
        if name not in clips:
            raise ConfigError(f"{where}: no animation of that name in {gpath} "
                              f"(it has {', '.join(clips) or 'none'})")
        anim_name = sec.str("animation", name)
        where = f"{mp}: clip {name!r} (animation {anim_name!r})"
        along = _dim_named(kset, sec.str("along"), where, "along = ")
        b = _behavior(kset, sec, where)
        anchor = _anchor(kset, sec, where)
        lo, hi = sec.vector("range", 2)
        smooth = sec.str("interpolation", "smooth", choices=("smooth", "linear")) == "smooth"
        sec.check_unknown()
        times, quats = reader.sample(clips[name], joint_node, skel, where)
        span = times[-1] - times[0]
        keys = []
        for i, (t, q) in enumerate(zip(times, quats, strict=True)):
            u = (t - times[0]) / span if span > 0 else 0.0
            coords = anchor.copy()
            coords[along] = _coord(kset, along, lo + u * (hi - lo), f"{where} keyframe {i}")
            keys.append(Keyframe(anim_name, i, coords, b, q))
        out.append(Animation(anim_name, b, along, anchor, smooth, keys))
    root.check_unknown()
    return out


class _Reader:
    """Accessor data and pose sampling of one loaded glTF."""

    def __init__(self, gltf, path: Path) -> None:
        self.gltf = gltf
        self.path = path
        self._buffers: dict[int, bytes] = {}
        self.parent = np.full(len(gltf.nodes), -1)
        for i, n in enumerate(gltf.nodes):
            for c in n.children or []:
                self.parent[c] = i
        self.rest = np.array([_wxyz(n.rotation) for n in gltf.nodes]).reshape(-1, 4)

    def _buffer(self, i: int) -> bytes:
        if i not in self._buffers:
            buf = self.gltf.buffers[i]
            if buf.uri is None:
                data = self.gltf.binary_blob()
            elif buf.uri.startswith("data:"):
                data = self.gltf.decode_data_uri(buf.uri)
            else:
                data = (self.path.parent / buf.uri).read_bytes()
            self._buffers[i] = data
        return self._buffers[i]

    def accessor(self, i: int) -> np.ndarray:
        acc = self.gltf.accessors[i]
        view = self.gltf.bufferViews[acc.bufferView]
        dtype = np.dtype(_DTYPES[acc.componentType])
        ncomp = _COMPONENTS[acc.type]
        stride = view.byteStride or dtype.itemsize * ncomp
        data = self._buffer(view.buffer)
        start = (view.byteOffset or 0) + (acc.byteOffset or 0)
        rows = np.ndarray((acc.count, ncomp), dtype=dtype, buffer=data, offset=start,
                          strides=(stride, dtype.itemsize)).astype(float)
        if acc.normalized:
            rows = np.maximum(rows / _NORM[acc.componentType], -1.0)
        return rows

    def sample(self, clip, joint_node: dict[str, int], skel, where: str
               ) -> tuple[np.ndarray, np.ndarray]:
        """Key times (K,) and retargeted local rotations (K, J, 4) of a clip."""
        tracks = {}
        for ch in clip.channels:
            if ch.target.path != "rotation" or ch.target.node is None:
                continue
            smp = clip.samplers[ch.sampler]
            t = self.accessor(smp.input)[:, 0]
            v = self.accessor(smp.output)
            mode = smp.interpolation or "LINEAR"
            if mode == "CUBICSPLINE":
                v = v.reshape(len(t), 3, 4)
            tracks[ch.target.node] = (t, v, mode)
        if not tracks:
            raise ConfigError(f"{where}: the clip has no rotation channels")
        times = np.unique(np.concatenate([t for t, _, _ in tracks.values()]))
        local = np.broadcast_to(self.rest, (len(times),) + self.rest.shape).copy()
        for node, (t, v, mode) in tracks.items():
            local[:, node] = _track_at(t, v, mode, times)
        world = self._world(local)
        world_rest = self._world(self.rest[None])[0]
        # The character's own frame is that of the node above its top mapped joint (an
        # armature may turn the whole rig); rotations are measured in it.
        top = next(joint_node[n] for n in skel.names if n in joint_node)
        while self.parent[top] >= 0 and top in joint_node.values():
            top = self.parent[top]
        frame = world_rest[top] if top not in joint_node.values() else np.array([1.0, 0, 0, 0])
        out = np.zeros((len(times), skel.n_joints, 4))
        offset = np.zeros_like(out)  # O_j: rotation away from rest, in the skeleton's frame
        for j, name in enumerate(skel.names):
            if name in joint_node:
                n = joint_node[name]
                away = rot.mul(world[:, n], rot.conj(world_rest[n]))
                offset[:, j] = rot.mul(rot.conj(frame), rot.mul(away, frame))
            elif skel.parents[j] >= 0:
                offset[:, j] = offset[:, skel.parents[j]]
            else:
                offset[:, j] = [1.0, 0.0, 0.0, 0.0]
            p = skel.parents[j]
            out[:, j] = offset[:, j] if p < 0 else rot.mul(rot.conj(offset[:, p]), offset[:, j])
        return times, rot.normalize(out)

    def _world(self, local: np.ndarray) -> np.ndarray:
        """World rotations (K, nodes, 4) from local ones, root nodes first by recursion order."""
        world = np.empty_like(local)
        done = np.zeros(local.shape[1], dtype=bool)

        def visit(i: int) -> None:
            p = self.parent[i]
            if p >= 0 and not done[p]:
                visit(p)
            world[:, i] = local[:, i] if p < 0 else rot.mul(world[:, p], local[:, i])
            done[i] = True

        for i in range(local.shape[1]):
            if not done[i]:
                visit(i)
        return world


def _wxyz(xyzw) -> list[float]:
    if xyzw is None:
        return [1.0, 0.0, 0.0, 0.0]
    x, y, z, w = xyzw
    return [w, x, y, z]


def _track_at(t: np.ndarray, v: np.ndarray, mode: str, at: np.ndarray) -> np.ndarray:
    """A rotation track (glTF xyzw values) sampled at times ``at`` -> (len(at), 4) wxyz."""
    if mode == "CUBICSPLINE":
        vals, a_in, b_out = v[:, 1], v[:, 0], v[:, 2]
    else:
        vals = v
    q = rot.normalize(vals[:, [3, 0, 1, 2]])
    i = np.clip(np.searchsorted(t, at, side="right") - 1, 0, len(t) - 1)
    j = np.minimum(i + 1, len(t) - 1)
    dt = np.where(j > i, t[j] - t[i], 1.0)
    u = np.clip((at - t[i]) / dt, 0.0, 1.0)[:, None]
    if mode == "STEP" or len(t) == 1:
        return q[i]
    if mode == "CUBICSPLINE":
        h = dt[:, None]
        p = ((2 * u**3 - 3 * u**2 + 1) * vals[i] + (u**3 - 2 * u**2 + u) * h * b_out[i]
             + (-2 * u**3 + 3 * u**2) * vals[j] + (u**3 - u**2) * h * a_in[j])
        return rot.normalize(p[:, [3, 0, 1, 2]])
    return rot.slerp(q[i], q[j], u)


def write_set_toml(kset: KeyframeSet, animations: list[Animation], out: str | Path) -> None:
    """Write animations as a complete, editable keyframe set in ``kset``'s space."""
    lines = [f"# Keyframe set written by `interact keyframes import` from {kset.path}'s space.",
             "", f'skeleton = "{kset.skeleton.source}"',
             "behaviors = [" + ", ".join(f'"{b}"' for b in kset.behaviors) + "]",
             f"blend_time = {kset.blend_time:g}", "", "[correspondence]",
             f"stride_front = {kset.stride_front:g}", f"stride_side = {kset.stride_side:g}"]
    for d in kset.dims:
        lines += ["", f"[dimension.{d.name}]",
                  f"range = [{d.show(d.lo)}, {d.show(d.hi)}]"]
        if d.unit:
            lines.append(f'unit = "{d.unit}"')
        lines += [f"periodic = {str(d.periodic).lower()}", f"default = {d.show(d.default)}",
                  f"lateral = {str(d.lateral).lower()}"]
    names = kset.skeleton.names
    for a in animations:
        dim = kset.dims[a.along]
        fixed = ", ".join(f"{d.name} = {d.show(c)}" for i, (d, c)
                          in enumerate(zip(kset.dims, a.anchor, strict=True)) if i != a.along)
        lines += ["", "[[animation]]", f'name = "{a.name}"', f'b = "{kset.behaviors[a.b]}"',
                  f'along = "{dim.name}"', f"at = {{ {fixed} }}",
                  f'interpolation = "{"smooth" if a.smooth else "linear"}"']
        for k in a.keys:
            lines += ["", "[[animation.key]]", f"at = {dim.show(k.coords[a.along])}",
                      "[animation.key.pose]"]
            euler = rot.to_euler_xyz(k.quats)
            for n, q, e in zip(names, k.quats, euler, strict=True):
                if rot.angle_between(q, np.array([1.0, 0.0, 0.0, 0.0])) > math.radians(1e-4):
                    lines.append(f"{n} = [{', '.join(f'{v:.6g}' for v in e)}]")
    try:
        Path(out).write_text("\n".join(lines) + "\n")
    except OSError as exc:
        raise ConfigError(f"{out}: cannot write: {exc.strerror}") from None
