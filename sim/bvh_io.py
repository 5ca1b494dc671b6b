"""A reaction as BVH (Biovision hierarchy) for motion-capture tools, written with ``bvhio``.

One character per file. The hierarchy is the skeleton's: ``pelvis`` is the ROOT with six
channels (its world position and rotation: the rigid body's frame S_r times the root's own
transform), every other joint three rotation channels in Z X Y order (the usual mocap
order) about its parent-relative rest offset; every end joint gets an End Site a few
centimetres along its bone. Units: metres, y up, the character starting at the origin facing
+z (the project's world frame).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from common import rotations as rot
from common.errors import UserError
from sim.clip import Clip, world_transforms
from sim.skeleton import Skeleton

ROTATIONS = ["Zrotation", "Xrotation", "Yrotation"]
END_SITE = 0.06  # m along the last bone


def _bvhio():
    with warnings.catch_warnings():  # bvhio imports PyGLM by its old name
        warnings.simplefilter("ignore", PendingDeprecationWarning)
        try:
            import bvhio
        except ImportError:
            raise UserError("BVH export needs the bvhio package: pip install "
                            "'interact[bvh]'") from None
    return bvhio


def write_bvh(skel: Skeleton, clip: Clip, out: str | Path) -> Path:
    """Write ``clip`` to ``out`` (.bvh); the frame time is the clip's first interval."""
    bvhio = _bvhio()
    import glm  # PyGLM, bvhio's vector type

    out = Path(out)
    if clip.frames < 2:
        raise UserError(f"{clip.name}: a BVH needs at least two frames")
    root_pos = world_transforms(skel, clip)[:, 0, :3, 3]
    root_rot = rot.mul(clip.quat, clip.joints[:, 0])
    rest = skel.rest_positions()
    joints = []
    for j, name in enumerate(skel.names):
        node = bvhio.BvhJoint(name, glm.vec3(*(float(v) for v in (
            root_pos[0] if j == 0 else skel.offsets[j]))))
        node.Channels = (["Xposition", "Yposition", "Zposition"] if j == 0 else []) + ROTATIONS
        p = int(skel.parents[j])
        if p >= 0:
            joints[p].Children.append(node)
            bone = rest[j] - rest[p]
            node.EndSite = glm.vec3(*(END_SITE * bone / max(np.linalg.norm(bone), 1e-9)))
        quats = root_rot if j == 0 else clip.joints[:, j]
        for f in range(clip.frames):
            pos = root_pos[f] if j == 0 else skel.offsets[j]
            w, x, y, z = (float(v) for v in quats[f])
            node.Keyframes.append(bvhio.Pose(glm.vec3(*(float(v) for v in pos)),
                                             glm.quat(w, x, y, z)))
        joints.append(node)
    frame_time = float(clip.t[1] - clip.t[0])
    try:
        bvhio.writeBvh(str(out), bvhio.BvhContainer(joints[0], clip.frames, frame_time),
                       percision=6)
    except OSError as exc:
        raise UserError(f"--out {out}: cannot write: {exc.strerror or exc}") from None
    return out
