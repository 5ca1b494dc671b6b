"""glTF round trip: clips written into a file, read back and placed, give the same poses."""

from __future__ import annotations

import numpy as np
import pygltflib
import pytest

from common import rotations as rot
from common.errors import ConfigError
from interact.cli import main
from sim.gltf_io import import_clips
from sim.interpolation import PoseSpace
from sim.keyframes import load_keyframe_set
from sim.skeleton import forward_kinematics


def _world_offsets(skel, local):
    """Rotation away from rest of every joint's frame, (K, J, 4), from local rotations."""
    g = np.empty_like(local)
    for j, p in enumerate(skel.parents):
        g[:, j] = local[:, j] if p < 0 else rot.mul(g[:, p], local[:, j])
    return g


def write_rig(path, skel, clips, seed=3):
    """A glTF whose rig differs from the skeleton the way exported rigs do: a turned armature
    node above the root, random bone rolls (rest rotations) and an unmapped twist node inside the
    left upper arm. Node names are ``rig_<joint>``; ``clips`` maps name -> (times, local
    rotations (K, J, 4) in the skeleton's convention)."""
    rng = np.random.default_rng(seed)
    j_count = skel.n_joints
    roll = rot.normalize(rng.normal(size=(j_count, 4)))
    arm_rot = rot.from_axis_angle(np.array([0.0, 1.0, 0.0]), np.pi / 2)  # rig faces +x
    twist_rest = rot.from_axis_angle(np.array([0.0, 1.0, 0.0]), 0.7)
    nodes = [pygltflib.Node(name="Armature", rotation=_xyzw(arm_rot), children=[1])]
    node_of = {}
    twist_node = None
    for j, name in enumerate(skel.names):
        node_of[j] = len(nodes)
        nodes.append(pygltflib.Node(name=f"rig_{name}", rotation=_xyzw(roll[j]),
                                    translation=skel.offsets[j].tolist(), children=[]))
        if name == "shoulder_l":
            twist_node = len(nodes)
            nodes.append(pygltflib.Node(name="upperarm_twist_l", rotation=_xyzw(twist_rest),
                                        children=[]))
    for j, p in enumerate(skel.parents):
        if p < 0:
            continue
        parent_node = twist_node if skel.names[p] == "shoulder_l" else node_of[p]
        nodes[parent_node].children.append(node_of[j])
    nodes[node_of[skel.index("shoulder_l")]].children.append(twist_node)
    # rest world rotation of each joint node
    w_rest = {}
    for j, p in enumerate(skel.parents):
        above = arm_rot if p < 0 else w_rest[p]
        if p >= 0 and skel.names[p] == "shoulder_l":
            above = rot.mul(above, twist_rest)
        w_rest[j] = rot.mul(above, roll[j])
    blob = bytearray()
    accessors, views, animations = [], [], []

    def add(array, kind):
        data = np.ascontiguousarray(array, dtype=np.float32)
        views.append(pygltflib.BufferView(buffer=0, byteOffset=len(blob), byteLength=data.nbytes))
        blob.extend(data.tobytes())
        acc = pygltflib.Accessor(bufferView=len(views) - 1, componentType=5126,
                                 count=len(data), type=kind)
        if kind == "SCALAR":
            acc.min, acc.max = [float(data.min())], [float(data.max())]
        accessors.append(acc)
        return len(accessors) - 1

    for name, (times, local) in clips.items():
        # rotations away from rest, turned into the armature's frame
        g = rot.mul(arm_rot, rot.mul(_world_offsets(skel, local), rot.conj(arm_rot)))
        t_acc = add(times, "SCALAR")
        channels, samplers = [], []
        for j, p in enumerate(skel.parents):
            w = rot.mul(g[:, j], w_rest[j])  # animated world rotation of the node
            if p < 0:
                above = np.broadcast_to(arm_rot, w.shape)
            else:
                above = rot.mul(g[:, p], w_rest[p])
                if skel.names[p] == "shoulder_l":
                    above = rot.mul(above, twist_rest)
            node_local = rot.mul(rot.conj(above), w)
            samplers.append(pygltflib.AnimationSampler(
                input=t_acc, output=add(node_local[:, [1, 2, 3, 0]], "VEC4"),
                interpolation="LINEAR"))
            channels.append(pygltflib.AnimationChannel(
                sampler=len(samplers) - 1,
                target=pygltflib.AnimationChannelTarget(node=node_of[j], path="rotation")))
        animations.append(pygltflib.Animation(name=name, channels=channels, samplers=samplers))
    gltf = pygltflib.GLTF2(scene=0, scenes=[pygltflib.Scene(nodes=[0])], nodes=nodes,
                           accessors=accessors, bufferViews=views, animations=animations,
                           buffers=[pygltflib.Buffer(byteLength=len(blob))])
    gltf.set_binary_blob(bytes(blob))
    gltf.save_binary(str(path))


def _xyzw(q):
    return [float(q[1]), float(q[2]), float(q[3]), float(q[0])]


def _mapping(path, skel, clips_toml):
    joints = "\n".join(f'"rig_{n}" = "{n}"' for n in skel.names)
    path.write_text(f'gltf = "rig.glb"\n[joints]\n{joints}\n{clips_toml}')


def test_clips_round_trip_to_the_same_poses(kset, tmp_path):
    skel = kset.skeleton
    fall = kset.animation("fall_forward")
    walk = kset.animation("walk")
    clips = {
        "Fall": (np.array([0.0, 0.4, 0.9, 1.5]), np.stack([k.quats for k in fall.keys])),
        "Walk": (np.arange(9) / 24.0,
                 np.stack([k.quats for k in walk.keys] + [walk.keys[0].quats])),
    }
    write_rig(tmp_path / "rig.glb", skel, clips)
    _mapping(tmp_path / "map.toml", skel, """
[[clip]]
name = "Fall"
animation = "fall_in"
along = "theta_z"
range = [15, 90]
at = { d_z = 0.25 }
[[clip]]
name = "Walk"
animation = "walk_in"
along = "d_z"
range = [0, 1]
""")
    anims = {a.name: a for a in import_clips(kset, tmp_path / "map.toml")}
    fall_in, walk_in = anims["fall_in"], anims["walk_in"]
    iz, idz = kset.dim("theta_z"), kset.dim("d_z")
    # key times map linearly onto the range: 0, 0.4, 0.9, 1.5 s -> 15 .. 90 degrees
    np.testing.assert_allclose(np.degrees([k.coords[iz] for k in fall_in.keys]),
                               [15, 35, 60, 90], atol=1e-5)
    assert all(k.coords[idz] == 0.25 for k in fall_in.keys)
    assert len(walk_in.keys) == 9 and walk_in.keys[-1].coords[idz] == pytest.approx(1.0)
    for got, want in zip(fall_in.keys + walk_in.keys[:8], fall.keys + walk.keys, strict=True):
        dots = np.abs(np.sum(got.quats * want.quats, axis=-1))
        assert dots.min() > 0.9999, (got.animation, got.index)
    # the same joint positions, so the retarget is right and not only self-consistent
    fk_got = forward_kinematics(skel, np.stack([k.quats for k in fall_in.keys]))
    fk_want = forward_kinematics(skel, np.stack([k.quats for k in fall.keys]))
    np.testing.assert_allclose(fk_got[..., :3, 3], fk_want[..., :3, 3], atol=1e-5)

    # `interact keyframes import` writes an editable set that loads back to the same poses
    out = tmp_path / "imported.toml"
    assert main(["keyframes", "import", str(tmp_path / "map.toml"), "--out", str(out)]) == 0
    back = load_keyframe_set(out)
    space = PoseSpace(back)
    for a in back.animations:
        ref = anims[a.name]
        q = np.stack([k.coords for k in ref.keys])
        got = space.pose(q, ref.b)
        dots = np.abs(np.sum(got * np.stack([k.quats for k in ref.keys]), axis=-1))
        assert dots.min() > 0.9999


def test_a_set_imports_a_mapping_live(kset, tmp_path):
    skel = kset.skeleton
    lean = kset.animation("fall_left").keys
    write_rig(tmp_path / "rig.glb", skel,
              {"Lean": (np.array([0.0, 1.0]), np.stack([lean[0].quats, lean[2].quats]))})
    _mapping(tmp_path / "map.toml", skel, """
[[clip]]
name = "Lean"
animation = "lean"
along = "theta_x"
range = [20, 70]
at = { d_x = 0.25 }
""")
    text = (kset.path and open(kset.path).read())
    (tmp_path / "set.toml").write_text(
        text + '\n[[import]]\nmapping = "map.toml"\n')
    live = load_keyframe_set(tmp_path / "set.toml")
    assert len(live.keyframes) == len(kset.keyframes) + 2
    space = PoseSpace(live)
    ix, idx = live.dim("theta_x"), live.dim("d_x")
    q = np.zeros((1, len(live.dims)))
    q[0, ix], q[0, idx] = np.radians(70), 0.25
    assert np.abs(np.sum(space.pose(q, 0)[0] * lean[2].quats, axis=-1)).min() > 0.9999


@pytest.mark.parametrize(("clip", "message"), [
    ('[[clip]]\nname = "Nope"\nalong = "d_z"\nrange = [0, 1]\n',
     "clip 'Nope': no animation of that name"),
    ('[[clip]]\nname = "Walk"\nalong = "d_q"\nrange = [0, 1]\n', "along = d_q: unknown dimension"),
    ('[[clip]]\nname = "Walk"\nalong = "theta_z"\nrange = [0, 120]\n',
     "outside the declared range"),
])
def test_bad_mappings_are_refused_with_the_clip_named(kset, tmp_path, clip, message):
    walk = kset.animation("walk").keys
    write_rig(tmp_path / "rig.glb", kset.skeleton,
              {"Walk": (np.array([0.0, 1.0]), np.stack([walk[0].quats, walk[1].quats]))})
    _mapping(tmp_path / "map.toml", kset.skeleton, clip)
    with pytest.raises(ConfigError, match=message) as err:
        import_clips(kset, tmp_path / "map.toml")
    assert str(tmp_path / "map.toml") in str(err.value) and "\n" not in str(err.value)
