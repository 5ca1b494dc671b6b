"""The displayed character over the paper's Figure 9 grid: strong and weak pushes at h = 1.0 and
h = 0, every θpos and θdir (36 characters in one world, pushed at 0.5 s), posed by the display
layers as the renderer feeds them (every 10 ms sample, and each 30 fps frame). What a viewer
must believe: nothing in the floor, no foot floating, planted feet that stick, standing up
straight at rest, a push felt at once, joints a person can move, and the bare keyframe pose
when the layers are off."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pytest

from common import rotations as rot
from sim.config import load_sim_config
from sim.correspondence import Animator, behavior_indices
from sim.display import BodyFrame, Display, DisplayConfig, load_display_config
from sim.impacts import Impact
from sim.interpolation import PoseSpace
from sim.keyframes import load_keyframe_set
from sim.pose_figures import IMPACT_FORCE, IMPACT_WINDOW, _slides, pose_figures
from sim.skeleton import forward_kinematics
from sim.state import STATE_NAMES, tilt_angle
from sim.world import World

PUSH_AT = 0.5  # s
SECONDS = 9.5  # the strong pushes' stand-ups are at rest by 7.7 s: 1.5 s of it is seen
FPS = 30.0
GRID = [(force, h, pos, d) for force in ("strong", "weak") for h in (1.0, 0.0)
        for pos in (-45.0, 0.0, 45.0) for d in (-45.0, 0.0, 45.0)]
REST_SPEED = 0.02  # m/s: slower than this, upright, to the end of the run: at rest


@dataclass
class Grid:
    space: PoseSpace
    frames: list[BodyFrame]  # every update the display saw, in order
    shown: np.ndarray  # (F,) indices into frames of the 30 fps frames
    t: np.ndarray  # (F,) their times
    points: np.ndarray  # (F, N, P, 3)
    local: np.ndarray  # (F, N, J, 4)
    planted: np.ndarray  # (F, N, L)
    state: np.ndarray  # (F, N) names
    speed: np.ndarray  # (F, N)
    force: np.ndarray  # (F, N, 3)

    def figures(self):
        return pose_figures(self.space.kset.skeleton, self.t, self.points, self.local,
                            self.planted, self.state, self.speed,
                            np.linalg.norm(self.force, axis=-1))

    def where(self, force: str, h: float) -> list[int]:
        return [i for i, c in enumerate(GRID) if c[0] == force and c[1] == h]


@pytest.fixture(scope="module")
def grid() -> Grid:
    cfg = load_sim_config()
    cfg = replace(cfg, world=replace(cfg.world, spacing=8.0, character_contacts=False))
    world = World(cfg, len(GRID))
    for i, (force, h, pos, d) in enumerate(GRID):
        world.schedule_impact(Impact(at=PUSH_AT, force=getattr(cfg.impacts, force),
                                     duration=cfg.impacts.duration, h=h, pos_deg=pos,
                                     dir_deg=d, id=i))
    space = PoseSpace(load_keyframe_set())
    display = Display(space, len(GRID), load_display_config())
    frame_ms = {int(round(k * 1000 / FPS)) for k in range(int(SECONDS * FPS) + 1)}
    frames, shown, poses = [], [], []
    for step in range(int(round(SECONDS / world.dt)) + 1):
        if step:
            world.step()
        if step % 10 and step not in frame_ms:
            continue
        frame = BodyFrame.from_state(world.state(), world.applied_force.copy(),
                                     world.applied_point.copy())
        pose = display.update(frame)
        frames.append(frame)
        if step in frame_ms:
            shown.append(len(frames) - 1)
            poses.append(pose)
    shown_frames = [frames[k] for k in shown]
    return Grid(space, frames, np.array(shown), np.array([f.t for f in shown_frames]),
                np.stack([p.points for p in poses]), np.stack([p.local for p in poses]),
                np.stack([p.planted for p in poses]),
                np.array([f.state for f in shown_frames]),
                np.array([np.hypot(f.rdot[:, 0], f.rdot[:, 2]) for f in shown_frames]),
                np.stack([f.force for f in shown_frames]))


def test_no_point_goes_below_the_floor(grid):
    lowest = grid.points[..., 1].min(axis=(0, 2))  # per character, over every frame and point
    assert lowest.min() > -0.01, GRID[int(lowest.argmin())]


def test_no_foot_floats_while_upright_or_standing_up(grid):
    """Upright, or standing up once the body rises onto its feet (tilted less than 60 degrees:
    before that it still lies, on the insteps it has landed on)."""
    skel = grid.space.kset.skeleton
    clearance = skel.clearance()
    feet = [lb for lb in skel.limbs if lb.kind == "foot"]
    skin = [list(lb.contacts) + [lb.end] + [int(j) for j in np.flatnonzero(skel.parents == lb.end)]
            for lb in feet]
    tilt = np.array([tilt_angle(rot.to_matrix(grid.frames[k].quat)) for k in grid.shown])
    on_feet = (grid.state == "upright") | ((grid.state == "standing_up")
                                           & (tilt < np.radians(60.0)))
    lowest = np.min([(grid.points[..., s, 1] - clearance[s]).min(axis=-1) for s in skin], axis=0)
    assert on_feet.any(axis=0).all()
    worst = np.where(on_feet, lowest, 0.0).max(axis=0)
    assert worst.max() <= 0.01, (GRID[int(worst.argmax())], worst.max())


def _feet(grid: Grid) -> list[int]:
    return [k for k, lb in enumerate(grid.space.kset.skeleton.limbs) if lb.kind == "foot"]


def _stance_slides(grid: Grid, force: str) -> list[float]:
    """How far each planted foot slid over each stance phase, under ``force``'s pushes."""
    limbs = grid.space.kset.skeleton.limbs
    return [s for i in grid.where(force, 1.0) + grid.where(force, 0.0) for k in _feet(grid)
            for s in _slides(grid.points[:, i, list(limbs[k].contacts)],
                             grid.planted[:, i, k])]


def test_planted_feet_stick_and_carry_the_walk(grid):
    feet = _feet(grid)
    slides = _stance_slides(grid, "weak")
    assert len(slides) > 50 and np.percentile(slides, 95) <= 0.02
    walking = (grid.state == "upright") & (grid.speed > 0.15)
    assert walking.any(axis=0).sum() >= 30  # nearly every push makes it step
    share = grid.planted[..., feet][walking].mean()
    assert share >= 0.4, share


def test_planted_feet_stick_under_the_strong_pushes_too(grid):
    assert np.percentile(_stance_slides(grid, "strong"), 95) <= 0.02


def test_at_rest_it_stands_on_a_standing_keyframe(grid):
    kset = grid.space.kset
    cfg = DisplayConfig().settle
    standing = []
    for dz in cfg.standing_d_z:
        for dx in cfg.standing_d_x:
            q = kset.hub.copy()
            q[kset.dim("d_z")], q[kset.dim("d_x")] = dz, dx
            standing.append(grid.space.pose(q[None], 0)[0])
    standing = np.stack(standing)
    rested = 0
    for i in range(len(GRID)):
        still = (grid.state[:, i] == "upright") & (grid.speed[:, i] < REST_SPEED)
        if not still[-1]:
            continue
        since = len(still) - np.argmin(still[::-1]) if not still.all() else 0
        later = grid.t >= grid.t[since] + 1.5
        if not later.any():
            continue
        rested += 1
        off = np.degrees(rot.angle_between(grid.local[later, i][:, None], standing[None]))
        worst = off.max(axis=2).min(axis=1).max()  # the nearest standing keyframe, each frame
        assert worst <= 5.0, (GRID[i], worst)
    assert rested >= 30  # nearly all of them stood still again within the run


def test_a_weak_push_shows_at_once_its_height_readable(grid):
    skel = grid.space.kset.skeleton
    head, pelvis = skel.index("head"), skel.index("pelvis")
    on = grid.t >= PUSH_AT - 1e-9
    first = int(np.argmax(on))
    soon = on & (grid.t <= PUSH_AT + 0.3 + 1e-9)
    for h, sign in ((1.0, 1.0), (0.0, -1.0)):  # the chest gives; swept feet fold the body over
        for i in grid.where("weak", h):
            push = grid.force[soon, i][np.linalg.norm(grid.force[soon, i], axis=1) > 0][0]
            push = push / np.linalg.norm(push)
            rel = grid.points[soon, i, head] - grid.points[soon, i, pelvis]
            start = grid.points[first, i, head] - grid.points[first, i, pelvis]
            moved = ((rel - start) @ push * sign).max()
            assert moved >= 0.05, (GRID[i], moved)


def test_joints_turn_no_more_than_25_degrees_a_frame(grid):
    turn = np.degrees(rot.angle_between(grid.local[1:], grid.local[:-1])).max(axis=2)
    force = np.linalg.norm(grid.force, axis=-1)
    onset = (force[1:] > IMPACT_FORCE) & (force[:-1] <= IMPACT_FORCE)
    after = np.zeros_like(turn, dtype=bool)
    for k, i in np.argwhere(onset):
        after[:, i] |= (grid.t[1:] > grid.t[k + 1] - 1e-9) & (
            grid.t[1:] <= grid.t[k + 1] + IMPACT_WINDOW + 1e-9)
    assert turn[~after].max() <= 25.0


def test_the_keyframe_pose_keeps_to_the_joint_speed_limit(grid):
    """The limits layer on its own (the ground and feet layers off): between frames no joint
    turns faster than max_joint_speed, except just after an impact."""
    cfg = load_display_config()
    cfg = replace(cfg, ground=replace(cfg.ground, enabled=False))
    display = Display(grid.space, len(GRID), cfg)
    local = np.stack([display.update(f).local for f in grid.frames])
    t = np.array([f.t for f in grid.frames])
    force = np.stack([np.linalg.norm(f.force, axis=1) for f in grid.frames])
    speed = rot.angle_between(local[1:], local[:-1]).max(axis=2) / np.maximum(
        np.diff(t), 1e-9)[:, None]
    onset = np.argmax(force > cfg.limits.impact_force, axis=0)
    after = (t[1:, None] > t[onset][None] - 1e-9) & (
        t[1:, None] <= t[onset][None] + cfg.limits.impact_window + 1e-9)
    moving = np.diff(t) > 1e-6
    assert speed[moving[:, None] & ~after].max() <= cfg.limits.max_joint_speed * (1 + 1e-6)
    assert speed[moving[:, None] & after].max() > cfg.limits.max_joint_speed  # lifted there


def test_switched_off_it_is_the_keyframe_pose_in_s_r_exactly(grid):
    off = Display(grid.space, len(GRID), load_display_config().off())
    anim = Animator(grid.space, len(GRID))
    skel = grid.space.kset.skeleton
    prev = grid.frames[0].t
    for f in grid.frames[::7]:  # the bare layer keeps no state but the Animator's
        pose = off.update(f)
        q = anim.update(f.t - prev, f.rdot, f.theta,
                        behavior_indices(grid.space.kset, f.behavior))
        prev = f.t
        np.testing.assert_array_equal(pose.local, q)
        np.testing.assert_array_equal(pose.root_p, f.r)
        assert not pose.planted.any()
        s_r = forward_kinematics(skel, q)[..., :3, 3]  # what was drawn before the layers
        np.testing.assert_allclose(pose.world_p, f.r[:, None] + np.einsum(
            "nab,njb->nja", rot.to_matrix(f.quat), s_r), atol=1e-12)
    assert {STATE_NAMES.index(s) for f in grid.frames for s in f.state} >= {0, 1, 2, 3}
