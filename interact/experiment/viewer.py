"""What a viewer of a trial sees: the world positions of the displayed skeleton's joints.

The observer and the contact sheets see the character exactly as it is drawn: the displayed
pose of :class:`sim.display.Display` (the keyframe pose at the rigid body's point of Q, after
the display layers that plant its feet, ground it and make it flinch at a push), the one code
path the renderer's ``render.snapshot.KeyframePoser`` goes through too. It is stateful (it
integrates the distance walked, holds the foot locks), so it must see every frame in time
order.
"""

from __future__ import annotations

import numpy as np

from sim.display import BodyFrame, Display, load_display_config
from sim.interpolation import PoseSpace
from sim.keyframes import load_keyframe_set
from sim.state import CharacterState


class DisplayedJoints:
    """Frames in, (N, J, 3) world joint positions out, for N characters."""

    def __init__(self, n: int, keyframes: str | None = None,
                 space: PoseSpace | None = None) -> None:
        self.space = space or PoseSpace(load_keyframe_set(keyframes))
        self.skeleton = self.space.kset.skeleton
        self.display = Display(self.space, n, load_display_config())

    @property
    def joint_names(self) -> list[str]:
        return list(self.skeleton.names)

    def __call__(self, s: CharacterState, force: np.ndarray | None = None,
                 point: np.ndarray | None = None) -> np.ndarray:
        """The joints at the world's state ``s`` with the external ``force`` (N, 3) acting at
        ``point`` (N, 3) on each character (``World.applied_force``/``applied_point``)."""
        return self.display.update(BodyFrame.from_state(s, force, point)).world_p
