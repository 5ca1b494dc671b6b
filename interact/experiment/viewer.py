"""What a viewer of a trial sees: the world positions of the displayed skeleton's joints.

This is the one place that turns the simulation's state into what is drawn, for the
observer and the contact sheets: the keyframe pose at the rigid body's point of Q (the
correspondence function and the behaviour cross-fades, as ``render.snapshot.KeyframePoser``
feeds the renderer), put through the skeleton's forward kinematics in S_r and the rigid
body's world transform, exactly as ``render.character.CharacterModel`` places the drawn
body parts. It is stateful (it integrates the distance walked), so it must see every
frame in time order.
"""

from __future__ import annotations

import numpy as np

from sim.correspondence import Animator, behavior_indices
from sim.interpolation import PoseSpace
from sim.keyframes import load_keyframe_set
from sim.skeleton import forward_kinematics
from sim.state import BEHAVIOR_NAMES, CharacterState


class DisplayedJoints:
    """Frames in, (N, J, 3) world joint positions out, for N characters."""

    def __init__(self, n: int, keyframes: str | None = None,
                 space: PoseSpace | None = None) -> None:
        self.space = space or PoseSpace(load_keyframe_set(keyframes))
        self.skeleton = self.space.kset.skeleton
        self.animator = Animator(self.space, n)
        self._behavior_map = behavior_indices(self.space.kset, BEHAVIOR_NAMES)
        self._t: float | None = None

    @property
    def joint_names(self) -> list[str]:
        return list(self.skeleton.names)

    def __call__(self, s: CharacterState) -> np.ndarray:
        dt = 0.0 if self._t is None else s.time - self._t
        self._t = s.time
        q = self.animator.update(dt, s.rdot, s.theta, self._behavior_map[s.behavior])
        local = forward_kinematics(self.skeleton, q)[:, :, :3, 3]
        return s.r[:, None, :] + np.einsum("nij,nkj->nki", s.rot, local)
