"""The character AI of paper §3: it sets each character's goals and its behaviour B.

Goals are a position to walk to and a heading to face (NaN: none — stand where you are and
keep whatever heading the last push left). B is "walk_and_fall" while standing, walking or
falling, and "stand_up" while getting up. The AI decides to stand up once a fallen character
has lain still for ``fallen_wait`` seconds, and gives up standing (§6.1) when the character
lies sideways (|θx| beyond ``give_up_side_tilt``), or when it slides: it does not start
while moving faster than ``give_up_slide_speed`` and stops once its feet have left the
spot it started from by ``give_up_slide_distance`` (§6.1: Dx, Dz ≠ 0).
"""

from __future__ import annotations

import numpy as np

from sim.config import SimConfig
from sim.controller import Controller, Kinematics
from sim.state import FALLEN, STAND_UP, STANDING_UP, UPRIGHT, WALK_AND_FALL


class CharacterAI:
    def __init__(self, cfg: SimConfig, n: int) -> None:
        self.cfg = cfg
        self.n = n
        self.behavior = np.full(n, WALK_AND_FALL, dtype=np.int64)
        self.goal_position = np.full((n, 3), np.nan)
        self.goal_heading = np.full(n, np.nan)
        self._any_position = self._any_heading = False

    def set_goal(
        self,
        ids: np.ndarray | list[int],
        position: np.ndarray | None = None,
        heading: np.ndarray | float | None = None,
    ) -> None:
        """Walk to ``position`` (world, y ignored) and/or face ``heading`` (θy, radians);
        NaN clears a goal."""
        ids = np.asarray(ids)
        if position is not None:
            self.goal_position[ids] = position
            self._any_position = bool(np.isfinite(self.goal_position[:, 0]).any())
        if heading is not None:
            # θy grows clockwise; the controller works with ψ = −θy.
            self.goal_heading[ids] = -np.asarray(heading, dtype=float)
            self._any_heading = bool(np.isfinite(self.goal_heading).any())

    def update(
        self, t: float, kin: Kinematics, controller: Controller
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Decide B for each character; return the target velocity (N, 3) and goal heading ψ
        (N,), each None where no character has one (most steps: cheaper for the controller)."""
        a = self.cfg.ai
        state = controller.state
        heading = self.goal_heading if self._any_heading else None
        if controller.all_upright and not self._any_position:
            self.behavior[:] = WALK_AND_FALL
            return None, heading
        has_goal = ~np.isnan(self.goal_position[:, 0])
        side_ok = np.abs(kin.theta[:, 0]) < a.give_up_side_tilt
        still = np.linalg.norm(kin.v, axis=1) < a.give_up_slide_speed
        slip = (controller.foot_point(kin) - controller.stand_pivot) * np.array([1.0, 0.0, 1.0])
        planted = np.linalg.norm(slip, axis=1) < a.give_up_slide_distance
        lain = (state == FALLEN) & (t - controller.state_since >= a.fallen_wait)
        b = self.behavior
        b[lain & side_ok & still] = STAND_UP
        b[(state == STANDING_UP) & ~(side_ok & planted)] = WALK_AND_FALL
        b[(state == UPRIGHT) | ((state == FALLEN) & ~lain)] = WALK_AND_FALL

        v_target = np.zeros((self.n, 3))
        if np.count_nonzero(has_goal):
            delta = (self.goal_position[has_goal] - kin.r[has_goal]) * np.array([1.0, 0.0, 1.0])
            dist = np.linalg.norm(delta, axis=1, keepdims=True)
            speed = np.minimum(a.walk_gain * dist, a.walk_speed)
            speed[dist < a.arrive_radius] = 0.0
            v_target[has_goal] = delta / np.maximum(dist, 1e-9) * speed
        return v_target, heading
