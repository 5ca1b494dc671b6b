"""What the renderer is given each frame (a :class:`Snapshot` of the session's state) and how
it becomes a :class:`render.scene.Scene`.

A snapshot holds only arrays and names, no simulation objects, so it can come from a
trajectory file, from a live session in another process (through a queue or shared memory) or
from a test. The renderer never steps anything: it draws the latest snapshot it was given.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from common import rotations as rot
from common.errors import UserError
from render import scene as S
from render.character import CharacterModel
from render.overlay import LEGEND, PhysicsOverlay
from sim.contacts import Contacts
from sim.display import DisplayedPose
from sim.skeleton import Skeleton, forward_kinematics, load_skeleton

# Force arrows, drawn on top of everything in a colour no character wears (render.character:
# shirts, skin, hair, trousers): length by the push's impulse where it is known (a recorded
# push, as a whole), else by the force; never shorter than a body's half width.
ARROW_M_PER_NS = 1.0 / 100.0  # m per N·s: the paper's strong push (600 N, 0.1 s) is 0.6 m
ARROW_M_PER_N = 1.0 / 1000.0
ARROW_MIN_LENGTH = 0.3
ARROW_MAX_LENGTH = 1.5
ARROW_RADIUS = 0.025
ARROW_COLOR = (0.62, 1.0, 0.05)  # lime
IMPACT_RADIUS = 0.04  # m: the marker at the impact point
POKE_COLOR = (1.0, 0.78, 0.10)
FORCE_EPS = 1e-6  # N: below this a force counts as absent
BOX_COLOR = (0.66, 0.52, 0.36)
BALL_COLOR = (0.30, 0.62, 0.70)
PROXY_COLOR = (0.35, 0.85, 0.95)
PROXY_RADIUS = 0.03  # m: the marker of a proxy whose size is not given


@dataclass
class Snapshot:
    """The state of every character at one time, world frame, SI units.

    ``rdot``/``theta`` (N, 3) are the rest of the rigid-body state R (what a pose source maps
    into the keyframe space). ``pose`` is the displayed character (:class:`sim.display.
    DisplayedPose`: every joint in the world, after the display layers), if a pose source
    computed it; ``joint_quats`` (N, J, 4) local joint rotations in S_r, if the sender has
    only those (a keyframe on its own); else the builder's pose source is asked, and without
    one the rest pose is drawn. ``force``/``point`` (N, 3) are the total external
    force on each character and where it acts. ``objects`` are the extra rigid bodies:
    (K, 3) positions, (K, 4) quaternions (``World.object_poses()``) and their K shapes, each
    with ``shape`` ("box" or "sphere") and ``size`` (half extents, or the radius) as in
    ``sim.config.ObjectConfig``; ``proxy`` the haptic proxies' positions, (3,) or (K, 3),
    or None, drawn as spheres of ``proxy_radius`` (the size they collide with; a marker of
    ``PROXY_RADIUS`` when not given).
    ``poke`` is the mouse's force being set up on screen: (point (3,), force (3,)) or None.
    ``arrows`` are the force arrows to draw when the sender knows more than the force now (a
    recorded push, held after it ended): per character (force (N, 3), point (N, 3), impulse
    N·s (N,; NaN: size by the force), alpha (N,)), alpha 0 = none; None: the builder's
    :class:`ArrowMemory` holds the forces it sees.
    ``contacts`` are what the physics overlay draws beside the body (sim.contacts: the
    contacts and their normal forces, the centre of pressure, the stance foot), or None.
    ``status`` lines go to the HUD as they are (loop rate, devices).
    """

    t: float
    r: np.ndarray
    quat: np.ndarray
    ids: np.ndarray | None = None
    rdot: np.ndarray | None = None
    theta: np.ndarray | None = None
    joint_quats: np.ndarray | None = None
    pose: DisplayedPose | None = None
    state: list[str] | None = None
    behavior: list[str] | None = None
    force: np.ndarray | None = None
    point: np.ndarray | None = None
    objects: tuple[np.ndarray, np.ndarray, Sequence[Any]] | None = None
    proxy: np.ndarray | None = None
    proxy_radius: np.ndarray | float | None = None
    poke: tuple[np.ndarray, np.ndarray] | None = None
    arrows: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
    contacts: Contacts | None = None
    status: list[str] = field(default_factory=list)

    @property
    def n(self) -> int:
        return len(self.r)

    def char_ids(self) -> np.ndarray:
        return np.arange(self.n) if self.ids is None else np.asarray(self.ids)

    def take(self, rows: slice) -> Snapshot:
        """The snapshot of some of its characters (what a pose source of those needs: the
        rigid-body state, states, behaviours, ids)."""
        def cut(v):
            return None if v is None else v[rows]

        return Snapshot(t=self.t, r=self.r[rows], quat=self.quat[rows], ids=cut(self.ids),
                        rdot=cut(self.rdot), theta=cut(self.theta),
                        joint_quats=cut(self.joint_quats),
                        pose=None if self.pose is None else self.pose.take(rows),
                        state=cut(self.state),
                        behavior=cut(self.behavior), force=cut(self.force),
                        point=cut(self.point),
                        arrows=None if self.arrows is None else tuple(
                            a[rows] for a in self.arrows),
                        contacts=None if self.contacts is None else self.contacts.take(rows))

    def acting(self) -> np.ndarray:
        """(N,) bool: characters with an external force on them now."""
        if self.force is None:
            return np.zeros(self.n, bool)
        return np.linalg.norm(self.force, axis=1) > FORCE_EPS


def force_arrows(point: np.ndarray, force: np.ndarray, color: tuple = ARROW_COLOR,
                 pull: bool = False, impulse: np.ndarray | None = None,
                 alpha: np.ndarray | float = 1.0) -> np.ndarray:
    """Arrows along the forces, their length growing linearly with the push's ``impulse``
    (N·s, ``ARROW_M_PER_NS``) or, without one, with the force (``ARROW_M_PER_N``), between
    the min and max lengths: ending at the application points (a push), or with ``pull``
    starting there (the mouse's spring, which pulls toward the cursor). ``alpha`` fades."""
    f = np.asarray(force, float).reshape(-1, 3)
    mag = np.linalg.norm(f, axis=1)
    by_force = mag * ARROW_M_PER_N
    size = by_force if impulse is None else np.where(  # NaN impulse: unknown, by the force
        np.isnan(impulse), by_force, np.nan_to_num(impulse) * ARROW_M_PER_NS)
    length = np.clip(size, ARROW_MIN_LENGTH, ARROW_MAX_LENGTH)
    v = f / np.maximum(mag, 1e-12)[:, None] * length[:, None]
    tip = np.asarray(point, float).reshape(-1, 3) + (v if pull else 0.0)
    return S.arrows(tip, v, ARROW_RADIUS, _rgba(color, alpha, len(f)))


def _rgba(color: tuple, alpha: np.ndarray | float, k: int) -> np.ndarray:
    out = np.empty((k, 4), np.float32)
    out[:, :3] = color[:3]
    out[:, 3] = alpha
    return out


PoseSource = Callable[["Snapshot"], DisplayedPose | None]
"""What gives :class:`SceneBuilder` the displayed pose of a snapshot (:class:`KeyframePoser`)."""


class KeyframePoser:
    """A pose source for :class:`SceneBuilder`: the displayed character of each snapshot
    (:class:`sim.display.Display`: the keyframe set's pose through the correspondence function,
    the behaviour cross-fades and the display layers, grounded in the world). Stateful (it
    integrates the distance walked, holds the foot locks), so it must see snapshots in time
    order; a jump back in time or a new number of characters starts it afresh. ``layers=False``
    draws the bare keyframe pose in S_r."""

    def __init__(self, set_path: str | None = None, display_config: str | None = None,
                 layers: bool = True) -> None:
        from sim.display import load_display_config
        from sim.interpolation import PoseSpace
        from sim.keyframes import load_keyframe_set

        self.space = PoseSpace(load_keyframe_set(set_path))
        cfg = load_display_config(display_config)
        self.config = cfg if layers else cfg.off()
        self.display = None

    @property
    def skeleton(self) -> Skeleton:
        return self.space.kset.skeleton

    def continue_from(self, other: KeyframePoser) -> None:
        """Take over ``other``'s place in time: the distance walked, the behaviour fades and
        the display layers' state (a reloaded set goes on from where the old one was, rather
        than from the start)."""
        from sim.display import Display

        if other.display is not None:
            self.display = Display(self.space, other.display.n, self.config)
            self.display.continue_from(other.display)

    def fork(self) -> KeyframePoser:
        """A copy in this one's place in time that goes on by itself: a moment to come back
        to with :meth:`continue_from` (replaying a push)."""
        twin = copy.copy(self)
        twin.continue_from(self)
        return twin

    def __call__(self, snap: Snapshot) -> DisplayedPose | None:
        from sim.display import BodyFrame, Display

        if snap.rdot is None or snap.theta is None or snap.behavior is None:
            return None
        if self.display is None or self.display.n != snap.n:
            self.display = Display(self.space, snap.n, self.config)
        state = snap.state if snap.state is not None else ["upright"] * snap.n
        return self.display.update(BodyFrame(snap.t, snap.r, snap.quat, snap.rdot, snap.theta,
                                             state, snap.behavior, snap.force, snap.point))


class SplitPoser:
    """Several keyframe sets side by side: the snapshot's characters split into equal
    consecutive groups, group k posed by ``posers[k]`` (``interact render --compare``). The
    sets must share one skeleton, since one character model draws them all."""

    def __init__(self, posers: list[KeyframePoser]) -> None:
        first = posers[0].skeleton
        for p in posers[1:]:
            s = p.skeleton
            if s.names != first.names or not np.allclose(s.offsets, first.offsets):
                raise UserError(f"{p.space.kset.path} uses the skeleton {s.source}, "
                                f"{posers[0].space.kset.path} {first.source}: sets compared "
                                "side by side must share one skeleton")
        self.posers = posers

    @property
    def skeleton(self) -> Skeleton:
        return self.posers[0].skeleton

    def __call__(self, snap: Snapshot) -> DisplayedPose | None:
        n = snap.n // len(self.posers)
        poses = [p(snap.take(slice(k * n, (k + 1) * n))) for k, p in enumerate(self.posers)]
        return None if any(q is None for q in poses) else DisplayedPose.join(poses)


class ArrowMemory:
    """Force arrows for snapshots that carry only the force now (a live session): each
    character's force while it acts (sized by the force: the impulse is known only once
    the push ends), then held ``hold_s`` after it ends, fading. Causal: it knows only the
    snapshots it has seen, in time order; a jump back in time or a new number of
    characters starts it afresh."""

    def __init__(self, hold_s: float = 0.5) -> None:
        self.hold_s = hold_s
        self._t: float | None = None
        self.n = -1

    def _reset(self, n: int) -> None:
        self.n = n
        self.force, self.point = np.zeros((n, 3)), np.zeros((n, 3))
        self.impulse = np.full(n, np.nan)  # NaN: sized by the force (force_arrows)
        self.end = np.full(n, -np.inf)  # when the last push stopped (inf: still acting)
        self.on = np.zeros(n, bool)

    def arrows(self, snap: Snapshot) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        if snap.n != self.n or self._t is None or snap.t < self._t:
            self._reset(snap.n)
            self._t = snap.t
        self._t = snap.t
        on = snap.acting()
        if on.any():
            self.force[on], self.point[on] = snap.force[on], snap.point[on]
            self.end[on] = np.inf
        self.end[self.on & ~on] = snap.t
        self.on = on
        after = snap.t - self.end
        alpha = np.where(on, 1.0, np.clip(1.0 - after / self.hold_s, 0.0, 1.0))
        return self.force, self.point, self.impulse, alpha


class SceneBuilder:
    """Snapshot -> Scene: the characters (posed), force arrows, objects, proxy and HUD, and
    the physics overlay while ``overlay.on`` (render.overlay; default: the shipped config's
    body, off)."""

    def __init__(self, skeleton: Skeleton | None = None,
                 pose_fn: PoseSource | None = None,
                 overlay: PhysicsOverlay | None = None) -> None:
        if skeleton is None:
            skeleton = (pose_fn.skeleton if isinstance(pose_fn, KeyframePoser | SplitPoser)
                        else load_skeleton())
        self.skeleton = skeleton
        self.model = CharacterModel(self.skeleton)
        self.pose_fn = pose_fn
        self.memory = ArrowMemory()
        self._overlay = overlay

    @property
    def overlay(self) -> PhysicsOverlay:
        if self._overlay is None:  # the shipped config read only when the overlay is asked
            self._overlay = PhysicsOverlay.of_config()
        return self._overlay

    @property
    def overlay_on(self) -> bool:
        return self._overlay is not None and self._overlay.on

    def placement(self, snap: Snapshot) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(r, quat, joints) of the characters as drawn: the displayed pose's world joints
        (the snapshot's, else the pose source's), or the sender's local rotations in S_r placed
        by the rigid bodies; joints None draws the rest pose in S_r."""
        if snap.joint_quats is not None:
            return snap.r, snap.quat, forward_kinematics(self.skeleton, snap.joint_quats)
        pose = snap.pose
        if pose is None and self.pose_fn is not None:
            pose = self.pose_fn(snap)
        if pose is None:
            return snap.r, snap.quat, None
        ident = np.tile([1.0, 0.0, 0.0, 0.0], (snap.n, 1))
        return np.zeros((snap.n, 3)), ident, pose.joints()

    def build(self, snap: Snapshot, hud: list[tuple[str, str]] | None = None) -> S.Scene:
        scene = S.Scene()
        if snap.n:
            rows, owners, casts = self.model.instances(*self.placement(snap),
                                                       snap.char_ids())
            scene.add_capsules(rows, owners, casts)
        overlay = self.overlay_on
        if overlay and snap.n:
            upright = np.asarray(snap.state if snap.state is not None else
                                 ["upright"] * snap.n) == "upright"
            self._overlay.add(scene, snap.r, snap.quat, snap.contacts, upright)
        self._add_force_arrows(scene, snap)
        if snap.poke is not None:
            p, f = snap.poke
            scene.add_arrows(force_arrows(p, f, POKE_COLOR, pull=True))
            scene.add_capsules(S.spheres(p, 0.022, POKE_COLOR))
        if snap.objects is not None and len(snap.objects[0]):
            pos, quat, shapes = snap.objects
            rots = rot.to_matrix(np.asarray(quat, float).reshape(-1, 4))
            for k, obj in enumerate(shapes):
                if obj.shape == "box":
                    scene.add_boxes(S.boxes(pos[k], rots[k], obj.size, BOX_COLOR))
                else:
                    scene.add_capsules(S.ellipsoids(pos[k], rots[k], np.full(3, obj.size[0]),
                                                    BALL_COLOR))
        if snap.proxy is not None:
            radius = PROXY_RADIUS if snap.proxy_radius is None else snap.proxy_radius
            scene.add_capsules(S.spheres(np.asarray(snap.proxy), radius, PROXY_COLOR))
        scene.hud = hud if hud is not None else hud_blocks(snap, [LEGEND] if overlay else None)
        return scene

    def _add_force_arrows(self, scene: S.Scene, snap: Snapshot) -> None:
        """The arrows the snapshot holds (a recorded push, held and fading), else those of
        :class:`ArrowMemory` (a live one: growing with its impulse, then fading); each with
        its impact point marked."""
        if snap.arrows is not None:
            force, point, impulse, alpha = snap.arrows
        elif snap.force is not None:
            force, point, impulse, alpha = self.memory.arrows(snap)
        else:
            return
        on = alpha > 0
        if not on.any():
            return
        impulse, alpha = impulse[on], alpha[on]
        scene.add_arrows(force_arrows(point[on], force[on], impulse=impulse, alpha=alpha))
        scene.add_on_top(S.spheres(point[on], IMPACT_RADIUS,
                                   _rgba(ARROW_COLOR, alpha, int(on.sum()))))


def hud_blocks(snap: Snapshot, extra: list[str] | None = None) -> list[tuple[str, str]]:
    """The HUD: time, controller state and behaviour B (each character when few, counts per
    state when many), the force acting, and the snapshot's status lines."""
    lines = [f"t = {snap.t:7.2f} s"]
    if snap.state is not None and snap.n:
        if snap.n <= 4:
            ids = snap.char_ids()
            for k in range(snap.n):
                b = f"  B: {snap.behavior[k]}" if snap.behavior is not None else ""
                lines.append(f"#{ids[k]} {snap.state[k]}{b}")
        else:
            names, counts = np.unique(np.asarray(snap.state), return_counts=True)
            lines.append(f"{snap.n} characters: " + ", ".join(
                f"{c} {n}" for n, c in zip(names, counts, strict=True)))
    on = snap.acting()
    if on.any():
        mags = np.linalg.norm(snap.force[on], axis=1)
        lines.append(f"force {mags.max():.0f} N" + (f" on {on.sum()}" if on.sum() > 1 else ""))
    lines += snap.status + (extra or [])
    return [("top-left", "\n".join(lines))]

