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
intermediate nodes or a turned armature give the same pose; the armature's own animation
(root motion, as `interact export gltf` writes on its ``body`` node) is not part of it.
glTF's axes are the skeleton's (+y up, the character facing +z). Translations and scales
are ignored: the skeleton has fixed bone lengths and the physics moves the body.

:func:`write_gltf` goes the other way: reactions as skinned glTF clips.

A set includes a mapping with ``[[import]] mapping = "FILE"``; ``interact keyframes import``
writes the clips out as an editable TOML set instead.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from common import rotations as rot
from common.configfile import load_toml
from common.errors import ConfigError, UserError
from sim.clip import Clip
from sim.keyframes import (
    Animation,
    Keyframe,
    KeyframeSet,
    _anchor,
    _behavior,
    _coord,
    _dim_named,
)
from sim.skeleton import Skeleton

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
        # armature may turn the whole rig, and its animation is root motion, which the
        # physics supplies); rotations are measured in it, as it is at each key time.
        top = next(joint_node[n] for n in skel.names if n in joint_node)
        while self.parent[top] >= 0 and top in joint_node.values():
            top = self.parent[top]
        if top in joint_node.values():
            frame = frame_rest = np.array([1.0, 0.0, 0.0, 0.0])
        else:
            frame, frame_rest = world[:, top], world_rest[top]
        out = np.zeros((len(times), skel.n_joints, 4))
        offset = np.zeros_like(out)  # O_j: rotation away from rest, in the skeleton's frame
        for j, name in enumerate(skel.names):
            if name in joint_node:
                n = joint_node[name]
                away = rot.mul(world[:, n], rot.conj(world_rest[n]))  # F(t) O_j F(rest)^-1
                offset[:, j] = rot.mul(rot.conj(frame), rot.mul(away, frame_rest))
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


# ---------------------------------------------------------------------------------- export
_FLOAT, _UINT16 = 5126, 5123
_ARRAY_BUFFER = 34962
BODY_NODE = "body"  # the rigid body's frame S_r: the skin's top joint, carrying root motion


def node_names(skel: Skeleton, prefix: str = "") -> list[str]:
    """The glTF node names of one exported character: its S_r node, then its joints."""
    return [prefix + BODY_NODE] + [prefix + n for n in skel.names]


def gltf_path(out: str | Path) -> Path:
    """``out`` as a glTF file name (.glb or .gltf), checked before any work is done."""
    out = Path(out)
    if out.suffix.lower() not in (".glb", ".gltf"):
        raise UserError(f"--out {out}: give a .glb or .gltf file")
    return out


def write_gltf(skel: Skeleton, clips: list[Clip], out: str | Path) -> Path:
    """Clips as a glTF 2.0 file (``.glb``, or ``.gltf`` with the data embedded): per clip a
    character (nodes ``body`` → ``pelvis`` → … , prefixed ``<clip name>:`` when there are
    several), skinned to a box-per-bone mesh so viewers and Blender show it, and one
    animation named like the clip: the body node's translation and rotation (S_r in the
    world), the root joint's translation in S_r and every joint's rotation, LINEAR.

    Rest (bind) pose: the skeleton's rest pose standing on the floor (S_r at the centre of
    mass height, no rotation), every joint frame aligned with the world as in
    :mod:`sim.skeleton`, so a joint's animated rotation is exactly its local rotation.
    """
    import pygltflib as g

    out = gltf_path(out)
    blob = bytearray()
    gltf = g.GLTF2(scene=0, scenes=[g.Scene(nodes=[])], asset=g.Asset(
        generator="interact export gltf", version="2.0"))

    def accessor(data: np.ndarray, kind: str, target: int | None = None,
                 minmax: bool = False) -> int:
        data = np.ascontiguousarray(data)
        while len(blob) % 4:
            blob.append(0)
        gltf.bufferViews.append(g.BufferView(buffer=0, byteOffset=len(blob),
                                             byteLength=data.nbytes, target=target))
        blob.extend(data.tobytes())
        ctype = _UINT16 if data.dtype == np.uint16 else _FLOAT
        rows = data.reshape(len(data), -1)
        acc = g.Accessor(bufferView=len(gltf.bufferViews) - 1, componentType=ctype,
                         count=len(data), type=kind)
        if minmax:
            acc.min, acc.max = rows.min(0).tolist(), rows.max(0).tolist()
        gltf.accessors.append(acc)
        return len(gltf.accessors) - 1

    several = len(clips) > 1
    rest = skel.rest_positions() + [0.0, skel.com_height, 0.0]  # world, standing
    for clip in clips:
        prefix = f"{clip.name}:" if several else ""
        first = len(gltf.nodes)
        names = node_names(skel, prefix)
        gltf.nodes.append(g.Node(name=names[0], translation=[0.0, skel.com_height, 0.0]))
        for j in range(skel.n_joints):
            gltf.nodes.append(g.Node(name=names[j + 1],
                                     translation=[float(v) for v in skel.offsets[j]]))
            parent = first + (0 if skel.parents[j] < 0 else int(skel.parents[j]) + 1)
            gltf.nodes[parent].children.append(len(gltf.nodes) - 1)
        joints = list(range(first, first + skel.n_joints + 1))
        bind = np.tile(np.eye(4, dtype=np.float32), (len(joints), 1, 1))
        bind[0, :3, 3] = -np.array([0.0, skel.com_height, 0.0])
        bind[1:, :3, 3] = -rest
        ibm = accessor(np.ascontiguousarray(bind.transpose(0, 2, 1)), "MAT4")  # column-major
        gltf.skins.append(g.Skin(name=prefix + "skeleton", joints=joints, skeleton=first,
                                 inverseBindMatrices=ibm))
        pos, nrm, jnt = _bone_boxes(skel, rest)
        prim = g.Primitive(attributes=g.Attributes(
            POSITION=accessor(pos, "VEC3", _ARRAY_BUFFER, minmax=True),
            NORMAL=accessor(nrm, "VEC3", _ARRAY_BUFFER),
            JOINTS_0=accessor(jnt, "VEC4", _ARRAY_BUFFER),
            WEIGHTS_0=accessor(np.tile(np.float32([1, 0, 0, 0]), (len(pos), 1)), "VEC4",
                               _ARRAY_BUFFER)))
        gltf.meshes.append(g.Mesh(name=prefix + "body_mesh", primitives=[prim]))
        gltf.nodes.append(g.Node(name=prefix + "mesh", mesh=len(gltf.meshes) - 1,
                                 skin=len(gltf.skins) - 1))
        gltf.scenes[0].nodes += [first, len(gltf.nodes) - 1]
        gltf.animations.append(_animation(g, clip, first, skel, accessor))
    gltf.buffers.append(g.Buffer(byteLength=len(blob)))
    gltf.set_binary_blob(bytes(blob))
    if out.suffix.lower() == ".gltf":
        gltf.convert_buffers(g.BufferFormat.DATAURI)
    try:
        gltf.save(str(out))
    except OSError as exc:
        raise UserError(f"--out {out}: cannot write: {exc.strerror or exc}") from None
    return out


def _animation(g, clip: Clip, first: int, skel: Skeleton, accessor) -> object:
    """One glTF animation: the body's translation and rotation, the root's translation,
    every joint's rotation, all on the clip's frame times."""
    time = accessor(clip.t.astype(np.float32)[:, None], "SCALAR", minmax=True)
    channels, samplers = [], []

    def track(node: int, path: str, values: np.ndarray, kind: str) -> None:
        samplers.append(g.AnimationSampler(input=time, output=accessor(
            values.astype(np.float32), kind), interpolation="LINEAR"))
        channels.append(g.AnimationChannel(sampler=len(samplers) - 1,
                                           target=g.AnimationChannelTarget(node=node,
                                                                           path=path)))

    xyzw = [1, 2, 3, 0]
    track(first, "translation", clip.r, "VEC3")
    track(first, "rotation", rot.normalize(clip.quat)[:, xyzw], "VEC4")
    track(first + 1, "translation", clip.root, "VEC3")
    for j in range(skel.n_joints):
        track(first + 1 + j, "rotation", rot.normalize(clip.joints[:, j])[:, xyzw], "VEC4")
    return g.Animation(name=clip.name, channels=channels, samplers=samplers)


def _bone_boxes(skel: Skeleton, rest: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                            np.ndarray]:
    """A box along every bone (skinned to the parent joint, which turns it) and a cube on
    every end joint (hands, feet, head): positions (V, 3) in the bind pose, flat normals,
    joint indices (V, 4) into the skin's joints (0 is the body node). Non-indexed triangles,
    36 vertices a box."""
    boxes = []  # (origin, axes (3, 3) as rows: u, v, along; extents (3,), skin joint)
    ends = set(range(skel.n_joints)) - {int(p) for p in skel.parents if p >= 0}
    for p, j in skel.bones():
        d = rest[j] - rest[p]
        length = float(np.linalg.norm(d))
        if length < 1e-6:
            continue
        w = d / length
        helper = np.array([1.0, 0.0, 0.0]) if abs(w[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
        u = np.cross(helper, w)
        u /= np.linalg.norm(u)
        boxes.append((rest[p], np.stack([u, np.cross(w, u), w]),
                      np.array([skel.radius[j], skel.radius[j], length]), p + 1, True))
    for j in sorted(ends):
        half = 1.3 * skel.radius[j]
        boxes.append((rest[j], np.eye(3), np.full(3, half), j + 1, False))
    pos, nrm, jnt = [], [], []
    for origin, axes, ext, joint, from_origin in boxes:
        for axis in range(3):
            for side in (-1.0, 1.0):
                a, b = [k for k in range(3) if k != axis]
                quad = []
                for sa, sb in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                    c = np.zeros(3)
                    c[axis], c[a], c[b] = side, sa, sb
                    if from_origin:  # along the bone: from the joint (0) to the child (1)
                        c[2] = (c[2] + 1.0) / 2.0
                        c[:2] *= ext[:2]
                        c[2] *= ext[2]
                    else:
                        c *= ext
                    quad.append(origin + c @ axes)
                normal = np.zeros(3)
                normal[axis] = side
                normal = normal @ axes
                tri = [quad[0], quad[1], quad[2], quad[0], quad[2], quad[3]]
                if np.dot(np.cross(tri[1] - tri[0], tri[2] - tri[0]), normal) < 0:
                    tri = tri[::-1]  # counter-clockwise seen from outside
                pos += tri
                nrm += [normal] * 6
                jnt += [[joint, 0, 0, 0]] * 6
    return (np.array(pos, np.float32), np.array(nrm, np.float32), np.array(jnt, np.uint16))
