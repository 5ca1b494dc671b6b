"""``interact export gltf|bvh``: a reaction leaves the project as skeletal animation that the
glTF and BVH libraries read back exactly, and `interact keyframes import` turns back into
the same poses."""

from __future__ import annotations

import bvhio
import numpy as np
import pygltflib
import pytest

from common import rotations as rot
from interact.cli import main
from interact.trajectories import load_trajectory
from render.trajectory import displayed_clips
from sim.clip import world_transforms
from sim.keyframes import load_keyframe_set

FPS = 30.0


@pytest.fixture(scope="module")
def push(tmp_path_factory):
    """Two characters, the first pushed hard to the chest (it falls), for 2 s."""
    path = tmp_path_factory.mktemp("export") / "push.csv"
    assert main(["simulate", "--characters", "2", "--duration", "2", "--impact",
                 "at=0.2,force=strong,h=1.0,pos=0,dir=0,id=0", "--out", str(path)]) == 0
    traj = load_trajectory(path)
    return path, traj, displayed_clips(traj, FPS)


def _accessor(g: pygltflib.GLTF2, i: int) -> np.ndarray:
    acc = g.accessors[i]
    view = g.bufferViews[acc.bufferView]
    n = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}[acc.type]
    start = (view.byteOffset or 0) + (acc.byteOffset or 0)
    return np.frombuffer(g.binary_blob(), np.float32, acc.count * n, start).reshape(acc.count, n)


def _node_world(g: pygltflib.GLTF2, anim: pygltflib.Animation, frame: int | None
                ) -> dict[str, np.ndarray]:
    """World 4x4 of every node at a frame of ``anim`` (None: the rest pose), as a viewer
    composes them."""
    trs = {}
    for ch in anim.channels if frame is not None else []:
        trs[(ch.target.node, ch.target.path)] = _accessor(
            g, anim.samplers[ch.sampler].output)[frame]
    parent = {c: i for i, n in enumerate(g.nodes) for c in n.children}
    out: dict[int, np.ndarray] = {}

    def world(i: int) -> np.ndarray:
        if i not in out:
            n = g.nodes[i]
            t = trs.get((i, "translation"), n.translation or [0, 0, 0])
            x, y, z, w = trs.get((i, "rotation"), n.rotation or [0, 0, 0, 1])
            m = np.eye(4)
            m[:3, :3] = rot.to_matrix(rot.normalize(np.array([w, x, y, z], float)))
            m[:3, 3] = t
            out[i] = m if i not in parent else world(parent[i]) @ m
        return out[i]

    return {g.nodes[i].name: world(i) for i in range(len(g.nodes))}


def test_gltf_holds_one_skinned_clip_per_character_as_displayed(tmp_path, push):
    path, traj, clips = push
    out = tmp_path / "reaction.glb"
    assert main(["export", "gltf", str(path), "--out", str(out)]) == 0
    skel = load_keyframe_set().skeleton
    g = pygltflib.GLTF2().load(str(out))
    frames = round(traj.duration * FPS) + 1
    assert [a.name for a in g.animations] == ["character_0", "character_1"]
    assert len(g.skins) == 2 and all(len(s.joints) == skel.n_joints + 1 for s in g.skins)
    for anim, skin, clip in zip(g.animations, g.skins, clips, strict=True):
        prefix = anim.name + ":"
        assert len(anim.channels) == skel.n_joints + 3  # body T, R; root T; every joint R
        times = _accessor(g, anim.samplers[0].input)[:, 0]
        assert len(times) == frames and times[-1] == pytest.approx(traj.duration, abs=1e-6)
        want = world_transforms(skel, clip)
        for f in (0, frames // 2, frames - 1):
            got = _node_world(g, anim, f)
            pos = np.array([got[prefix + n][:3, 3] for n in skel.names])
            np.testing.assert_allclose(pos, want[f, :, :3, 3], atol=1e-5)
        # the inverse bind matrices undo the nodes' rest transforms: the mesh binds at rest
        rest = _node_world(g, anim, None)
        ibm = _accessor(g, skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
        for k, node in enumerate(skin.joints):
            np.testing.assert_allclose(ibm[k] @ rest[g.nodes[node].name], np.eye(4),
                                       atol=1e-6)
    pushed = world_transforms(skel, clips[0])[:, 0, 1, 3]
    assert pushed.min() < 0.5  # the pelvis goes down with the fall in the file


def test_bvh_reads_back_with_bvhio_joint_for_joint(tmp_path, push):
    path, traj, clips = push
    out = tmp_path / "reaction.bvh"
    assert main(["export", "bvh", str(path), "--character", "0", "--out", str(out)]) == 0
    skel = load_keyframe_set().skeleton
    bvh = bvhio.readAsBvh(str(out))
    frames = round(traj.duration * FPS) + 1
    assert len(bvh.Root.layout()) == skel.n_joints
    assert bvh.FrameCount == frames and bvh.FrameTime == pytest.approx(1 / FPS)
    assert (bvh.FrameCount - 1) * bvh.FrameTime == pytest.approx(traj.duration)
    want = world_transforms(skel, clips[0])
    root = bvhio.readAsHierarchy(str(out))
    for f in (0, frames // 2, frames - 1):
        root.loadPose(f, recursive=True)
        for joint, _, _ in root.layout():
            np.testing.assert_allclose(np.array(joint.PositionWorld),
                                       want[f, skel.index(joint.Name), :3, 3], atol=1e-4)


def test_an_exported_clip_imported_back_gives_the_same_poses(tmp_path, push):
    path, traj, clips = push
    glb = tmp_path / "reaction.glb"
    assert main(["export", "gltf", str(path), "--character", "0", "--out", str(glb)]) == 0
    mapping = tmp_path / "mapping.toml"
    mapping.write_text('gltf = "reaction.glb"\n[[clip]]\nname = "character_0"\n'
                       'animation = "reaction"\nalong = "theta_z"\nrange = [-90, 90]\n'
                       'interpolation = "linear"\n')
    back = tmp_path / "back.toml"
    assert main(["keyframes", "import", str(mapping), "--out", str(back)]) == 0
    keys = load_keyframe_set(back).animation("reaction").keys
    got = np.array([k.quats for k in keys])
    assert got.shape == clips[0].joints.shape
    worst = np.degrees(rot.angle_between(got, clips[0].joints).max())
    assert worst < 0.5
    moved = np.degrees(rot.angle_between(clips[0].joints[0], clips[0].joints).max())
    assert moved > 30  # a real reaction, not the rest pose twice


@pytest.mark.parametrize("args, says", [
    (["gltf", "missing.csv", "--out", "x.glb"], "missing.csv: no such file"),
    (["gltf", "{push}", "--out", "x.txt"], "give a .glb or .gltf file"),
    (["bvh", "{push}", "--character", "7", "--out", "x.bvh"], "no character 7"),
    (["gltf", "{push}"], "usage: interact export gltf"),
    (["{push}"], "usage: interact export FILE.mcap --csv DIR"),
])
def test_export_refuses_bad_input_in_one_line(tmp_path, push, capsys, args, says):
    args = [a.replace("{push}", str(push[0])) for a in args]
    assert main(["export", *args]) == 2
    err = capsys.readouterr().err
    assert says in err and err.count("\n") == 1
