"""The displayed character: the keyframe pose placed in the world, after every layer.

This is the one code path for "the character as drawn". The renderer's pose source
(:class:`render.snapshot.KeyframePoser`), ``interact pose --positions``, the evaluation and the
exporters all call it::

    display = Display.from_files(n=4)        # the shipped keyframe set and configs/display.toml
    pose = display.update(BodyFrame.from_state(world.state(), force, point))   # in time order
    pose.points        # (N, P, 3) world positions, y up, metres: every joint, heels, toe tips,
    pose.point_names   #            hand tips, named here
    pose.planted       # (N, L) bool: which limbs (feet, then hands) are planted
    pose.joints()      # (N, J, 4, 4) world transforms of every joint: what the renderer draws

Layers, in order (each switched by ``configs/display.toml``; all off gives exactly the keyframe
pose in S_r of :class:`sim.correspondence.Animator`):

1. **Stride.** The walk and sidestep cycles advance with the distance covered: the stride and
   the phase map p(·) of eq. 8 are calibrated from the keyframes' own stance-foot travel
   (:func:`calibrate_cycles`), so the stance foot keeps pace with the ground at every phase.
2. **Settle.** At rest the cycles move to the nearest standing phase; a foot then left away from
   its place steps in.
3. **Flinch.** A damped spring bends spine, neck and arms away from a push at once, driven by
   the force's moment about the pelvis; a weak push shows, and its side and height read.
4. **Limits.** No joint turns faster than a person can, except just after an impact: the
   keyframe pose, and the grounded pose again after layer 5, last: what the floor clamps and
   the letting go of locks ask at once comes over a few frames. Planted limbs follow their
   locks, their knees and elbows held to the limit by drawing the end along the limb (a
   millimetre off the lock near full stretch, where the IK's knee would snap straight).
5. **Ground and feet.** The root (S_r as displayed) moves vertically so that the supporting part
   touches the floor: the planted feet and hands, else the lowest part of the body (of the
   trunk, when lying). A planted limb is locked where it landed (analytic two-bone IK, feet
   flat) until the keyframes or the cycle lift it, or it drifts, twists or cannot reach: then
   it steps. A locked foot rolls heel to toe onto whichever contact comes lowest, and a last
   pass keeps each planted contact over its place. Feet that would go below the floor turn up
   at the ankle, limbs are lifted, and nothing is left below it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from common import rotations as rot
from common.configfile import Section, load_toml, resolve_config
from common.errors import ConfigError
from common.settings import read_settings, setting
from sim import ik
from sim.correspondence import Animator, PhaseMap, behavior_indices
from sim.interpolation import PoseSpace
from sim.keyframes import KeyframeSet, load_keyframe_set
from sim.skeleton import Skeleton, point_positions, transforms, world_pose
from sim.state import STANDING_UP, STATE_NAMES, UPRIGHT, CharacterState, heading_frame, tilt_angle

DEFAULT_CONFIG = "display.toml"
UP = np.array([0.0, 1.0, 0.0])
FLOOR = np.array([1.0, 0.0, 1.0])  # keeps the part of a vector along the floor
MAX_TILT = math.radians(20.0)  # the most a foot turns up about its ankle out of the floor
ROLL_EPS = 0.002  # m: a locked foot's other contact this much lower takes over (it rolls)
CALIBRATION_SAMPLES = 720  # phases per cycle sampled to calibrate the stride
FLINCH_SUBSTEP = 0.004  # s: the spring is integrated in steps no longer than this
FORCE_EPS = 1e-6  # N
MIN_DT = 1e-6  # s: updates closer than this are the same moment
CLAMP_PASSES = 2  # lifting a limb by its end turns it a little: a second pass takes the rest
FEET_DOWN_MIN = 0.002  # m: a foot hovering less than this is on the floor
DROP_RATE = 0.5  # m/s the hips may sink or rise for the legs' reach
WARP_REACH = 0.9  # a leg swung wider for a long stride reaches at most this far forward
ROOT_RATE = 0.5  # m/s the root may move off the rigid body vertically
EASE_MAX = 0.02  # m: a limb's end is held at most this far off its target for its knee's sake


# -- configuration ---------------------------------------------------------------------------
# Each setting is declared once, here (common/settings.py reads a table from these fields);
# configs/display.toml lists every one with its default and says what it is for.

@dataclass(frozen=True)
class StrideConfig:
    enabled: bool = setting(True, doc="cycles advance with the distance covered")
    walk_speed: float = setting(0.15, min=0.0, unit="m/s",
                                doc="faster along a cycle's axis, only its stance foot plants")
    max_cadence: float = setting(2.5, min=0.0, min_exclusive=True, unit="cycles/s",
                                 doc="faster than this, the strides lengthen instead")


@dataclass(frozen=True)
class SettleConfig:
    enabled: bool = setting(True, doc="at rest, go to the nearest standing phase")
    rest_speed: float = setting(0.1, min=0.0, unit="m/s", doc="slower is at rest")
    rest_tilt: float = setting(math.radians(10.0), min=0.0, max=90.0, degrees=True,
                               doc="tilted less is at rest")
    time: float = setting(0.4, min=0.0, min_exclusive=True, unit="s",
                          doc="to reach the standing phase from the farthest phase")
    standing_d_z: tuple[float, float] = setting((0.0, 0.5), doc="walk phases that stand")
    standing_d_x: tuple[float, float] = setting((0.0, 0.5), doc="sidestep phases that stand")
    step_in: float = setting(0.01, min=0.0, unit="m",
                             doc="settled, a planted foot this far from its place steps in")

    def check(self, sec: Section) -> None:
        for key in ("standing_d_z", "standing_d_x"):
            if not all(0.0 <= v < 1.0 for v in getattr(self, key)):
                raise sec.error(key, "phases must be in [0, 1)")

    def standing(self, dim: str) -> tuple[float, ...] | None:
        return getattr(self, f"standing_{dim}", None)


@dataclass(frozen=True)
class GroundConfig:
    enabled: bool = setting(True, doc="the supporting part touches the floor")
    lying_from: float = setting(math.radians(35.0), min=0.0, max=90.0, degrees=True,
                                doc="tilts from here ...")
    lying_to: float = setting(math.radians(65.0), min=0.0, max=90.0, degrees=True,
                              doc="... to here move the support to the lowest part of the "
                                  "trunk")
    max_pelvis_drop: float = setting(0.12, min=0.0, unit="m",
                                     doc="the root may sink this much so planted legs reach")

    def check(self, sec: Section) -> None:
        if not self.lying_to > self.lying_from:
            raise sec.error("lying_to_deg", "must be above lying_from_deg")


@dataclass(frozen=True)
class FeetConfig:
    enabled: bool = setting(True, doc="planted limbs are locked where they landed")
    hands: bool = setting(True, doc="hands plant too when the keyframes put them down")
    plant_height: float = setting(0.02, min=0.0, min_exclusive=True, unit="m",
                                  doc="a contact this close to the floor can plant")
    lift_height: float = setting(0.05, min=0.0, min_exclusive=True, unit="m",
                                 doc="the keyframes lifting it this high release it")
    plant_speed: float = setting(0.3, min=0.0, min_exclusive=True, unit="m/s",
                                 doc="a contact moving faster in the keyframes cannot plant")
    foot_tilt: float = setting(math.radians(55.0), min=0.0, max=90.0, degrees=True,
                               doc="a sole tilted more from the floor cannot plant")
    max_drift: float = setting(0.25, min=0.0, min_exclusive=True, unit="m",
                               doc="a lock may hold a foot this far from the keyframes'")
    max_twist: float = setting(math.radians(35.0), min=0.0, max=180.0, degrees=True,
                               doc="a lock may hold a foot turned this far from the keyframes'")
    plant_time: float = setting(0.2, min=0.0, min_exclusive=True, unit="s",
                                doc="to blend into a lock")
    release_time: float = setting(0.2, min=0.0, min_exclusive=True, unit="s",
                                  doc="to blend out when the keyframes lift the limb")
    step_time: float = setting(0.3, min=0.0, min_exclusive=True, unit="s",
                               doc="of a step when a lock lets go on the floor")
    step_height: float = setting(0.05, min=0.0, unit="m", doc="how high such a step lifts")

    def check(self, sec: Section) -> None:
        if self.lift_height < self.plant_height:
            raise sec.error("lift_height", f"must be >= plant_height ({self.plant_height:g})")


@dataclass(frozen=True)
class FlinchConfig:
    enabled: bool = setting(True, doc="an additive hit reaction")
    frequency: float = setting(1.6, min=0.0, min_exclusive=True, unit="Hz", doc="undamped")
    damping: float = setting(0.6, min=0.0, max=0.99, doc="ratio")
    gain: float = setting(math.radians(7.5), min=0.0, degrees=True,
                          doc="peak bend per N m s of the push's angular impulse")
    min_lever: float = setting(0.3, min=0.0, unit="m",
                               doc="pushes near the pelvis bend as if this far from it")
    max_bend: float = setting(math.radians(35.0), min=0.0, max=90.0, min_exclusive=True,
                              degrees=True, doc="the bend saturates smoothly here")
    spine: float = setting(0.3, min=0.0, doc="share of the bend the spine takes")
    chest: float = setting(0.35, min=0.0, doc="share of the chest")
    neck: float = setting(0.2, min=0.0, doc="share of the neck")
    head: float = setting(0.15, min=0.0, doc="share of the head")
    arms: float = setting(0.6, min=0.0, doc="the shoulders lag by this share")

    @property
    def weights(self) -> dict[str, float]:
        return {"spine": self.spine, "chest": self.chest, "neck": self.neck,
                "head": self.head}


@dataclass(frozen=True)
class LimitsConfig:
    enabled: bool = setting(True, doc="joint speeds a person can do")
    max_joint_speed: float = setting(12.0, min=0.0, min_exclusive=True, unit="rad/s")
    impact_window: float = setting(0.1, min=0.0, unit="s",
                                   doc="after an impact starts, the limit is lifted this long")
    impact_force: float = setting(20.0, min=0.0, unit="N", doc="a force this strong is one")


LAYERS = {"stride": StrideConfig, "settle": SettleConfig, "ground": GroundConfig,
          "feet": FeetConfig, "flinch": FlinchConfig, "limits": LimitsConfig}


@dataclass(frozen=True)
class DisplayConfig:
    enabled: bool = True
    stride: StrideConfig = field(default_factory=StrideConfig)
    settle: SettleConfig = field(default_factory=SettleConfig)
    ground: GroundConfig = field(default_factory=GroundConfig)
    feet: FeetConfig = field(default_factory=FeetConfig)
    flinch: FlinchConfig = field(default_factory=FlinchConfig)
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    source: str = "(built-in defaults)"

    def off(self) -> DisplayConfig:
        """Every layer off: the keyframe pose in S_r exactly."""
        return replace(self, enabled=False)


def load_display_config(path: str | Path | None = None) -> DisplayConfig:
    """A display config (``configs/display.toml`` by default); settings a file leaves out
    keep their declared defaults. Errors name the file, the table and the key."""
    p = resolve_config(path, DEFAULT_CONFIG)
    return display_config(load_toml(p))


def display_config(root: Section) -> DisplayConfig:
    tables = {name: read_settings(cls, root.table(name)) for name, cls in LAYERS.items()}
    enabled = root.bool("enabled", True)
    root.check_unknown()
    return DisplayConfig(enabled, **tables, source=root.origin)


# -- inputs and outputs ----------------------------------------------------------------------

@dataclass
class BodyFrame:
    """What the display layer reads of N characters at one time (world frame, SI units): the
    rigid-body state, the controller state and behaviour B by name, and the external force
    on each character with its point of application (None: no force)."""

    t: float
    r: np.ndarray  # (N, 3)
    quat: np.ndarray  # (N, 4) world from S_r
    rdot: np.ndarray  # (N, 3)
    theta: np.ndarray  # (N, 3)
    state: list[str]
    behavior: list[str]
    force: np.ndarray | None = None  # (N, 3)
    point: np.ndarray | None = None  # (N, 3)

    @property
    def n(self) -> int:
        return len(self.r)

    @classmethod
    def from_state(cls, s: CharacterState, force: np.ndarray | None = None,
                   point: np.ndarray | None = None) -> BodyFrame:
        """From a world's :meth:`sim.world.World.state` (and ``applied_force/point``)."""
        from sim.state import BEHAVIOR_NAMES

        return cls(s.time, s.r, s.quat, s.rdot, s.theta, [STATE_NAMES[k] for k in s.state],
                   [BEHAVIOR_NAMES[k] for k in s.behavior], force, point)


@dataclass
class DisplayedPose:
    """N characters as displayed at time ``t``, in the world (y up, metres)."""

    t: float
    skeleton: Skeleton
    local: np.ndarray  # (N, J, 4) local joint rotations after every layer
    root_q: np.ndarray  # (N, 4) S_r as displayed: the body's orientation...
    root_p: np.ndarray  # (N, 3) ...and its origin after the ground offset
    world_r: np.ndarray  # (N, J, 3, 3) world rotations
    world_p: np.ndarray  # (N, J, 3)
    points: np.ndarray  # (N, P, 3) joints, then surface points (:attr:`point_names`)
    planted: np.ndarray  # (N, L) bool, limbs in :attr:`limb_names` order

    @property
    def point_names(self) -> list[str]:
        return self.skeleton.point_names

    @property
    def limb_names(self) -> list[str]:
        return [lb.name for lb in self.skeleton.limbs]

    def joints(self) -> np.ndarray:
        """(N, J, 4, 4) world transforms of every joint (what the renderer draws)."""
        return transforms(self.world_r, self.world_p)

    def planted_names(self, i: int) -> list[str]:
        """The limbs of character ``i`` that are planted."""
        return [name for name, p in zip(self.limb_names, self.planted[i], strict=True) if p]

    def take(self, rows: slice | np.ndarray) -> DisplayedPose:
        """Some of the characters."""
        return DisplayedPose(self.t, self.skeleton, *(getattr(self, f)[rows] for f in _ARRAYS))

    def moved(self, offset: np.ndarray) -> DisplayedPose:
        """The same poses displaced by ``offset`` (3,) in the world (a ghost beside)."""
        return replace(self, root_p=self.root_p + offset, world_p=self.world_p + offset,
                       points=self.points + offset)

    @staticmethod
    def join(poses: list[DisplayedPose]) -> DisplayedPose:
        """Characters posed apart (by several displays), as one pose."""
        return DisplayedPose(poses[0].t, poses[0].skeleton, *(
            np.concatenate([getattr(p, f) for p in poses]) for f in _ARRAYS))


_ARRAYS = ("local", "root_q", "root_p", "world_r", "world_p", "points", "planted")


# -- stride calibration ----------------------------------------------------------------------

@dataclass(frozen=True)
class Cycle:
    """A locomotion cycle of the set (the walk along d_z, the sidestep along d_x), calibrated:
    its phase map and, per phase sample, which foot is the stance foot (the one the cycle
    moves backward under the body, i.e. the one carrying it)."""

    dim: int  # index into Q
    behavior: int
    map: PhaseMap
    stance: np.ndarray  # (M, F) bool at phases arange(M) / M

    def stance_at(self, phase: np.ndarray) -> np.ndarray:
        m = len(self.stance)
        return self.stance[np.floor(np.mod(phase, 1.0) * m).astype(int) % m]


CYCLE_AXES = (("d_x", 0), ("d_z", 2))  # (dimension, S_r axis it travels along): side, front


def calibrate_cycles(space: PoseSpace) -> tuple[Cycle | None, Cycle | None]:
    """The (sideways, front) cycles of a set, calibrated from the keyframes' own foot travel.

    Along each cycle (every other coordinate at the hub) the feet are placed by forward
    kinematics; the stance foot is the one moving backward fastest relative to the body, and the
    cycle's stride is how far it travels per cycle. The phase map is the inverse of that travel,
    so the stance foot keeps pace with the ground at every phase. A set without such a cycle, or
    one whose feet do not travel, keeps eq. 8 (None).
    """
    kset, skel = space.kset, space.kset.skeleton
    feet = [lb for lb in skel.limbs if lb.kind == "foot"]
    out: list[Cycle | None] = []
    names = [d.name for d in kset.dims]
    for dim_name, axis in CYCLE_AXES:
        anims = [a for a in kset.animations if dim_name in names and a.along == names.index(
            dim_name)]
        if not anims or not feet:
            out.append(None)
            continue
        d, b = names.index(dim_name), anims[0].b
        m = CALIBRATION_SAMPLES
        phase = np.arange(m) / m
        q = np.tile(kset.hub, (m, 1))
        q[:, d] = kset.dims[d].lo + phase * kset.dims[d].span
        pose = space.pose_in(q, b)
        ident = np.tile([1.0, 0.0, 0.0, 0.0], (m, 1))
        _, wp = world_pose(skel, ident, np.zeros((m, 3)), pose)
        x = wp[:, [f.end for f in feet], axis]  # (M, F)
        rate = -(np.roll(x, -1, axis=0) - np.roll(x, 1, axis=0)) * (m / 2.0)  # backward, m/cycle
        stance_foot = np.argmax(rate, axis=1)
        travel = rate[np.arange(m), stance_foot]
        stride = float(np.clip(travel, 0.0, None).mean())
        if not stride > 0.02:
            out.append(None)
            continue
        travel = np.maximum(travel, 0.05 * stride)  # strictly increasing: the map inverts
        u = np.concatenate([[0.0], np.cumsum(0.5 * (travel + np.roll(travel, -1)) / m)])
        pmap = PhaseMap(float(u[-1]), u / u[-1], np.append(phase, 1.0))
        stance = stance_foot[:, None] == np.arange(len(feet))[None]
        out.append(Cycle(d, b, pmap, stance))
    return out[0], out[1]


# -- the layers ------------------------------------------------------------------------------

FREE, PLANTED, MOVING = 0, 1, 2


class Display:
    """The display layers for N characters; :meth:`update` once per sample, in time order.

    Stateful (distance walked, locks, the flinch spring, the last pose): a jump back in time
    starts it afresh.
    """

    def __init__(self, space: PoseSpace, n: int, config: DisplayConfig | None = None) -> None:
        self.space = space
        self.kset: KeyframeSet = space.kset
        self.skel: Skeleton = space.kset.skeleton
        self.n = n
        self.cfg = config or load_display_config()
        if self.cfg.enabled and self.cfg.feet.enabled and not self.skel.limbs:
            raise ConfigError(f"{self.skel.source}: the display layers need [[limb]] tables "
                              f"(feet and hands); or switch them off in {self.cfg.source}")
        on = self.cfg.enabled and self.cfg.stride.enabled
        self.cycles = calibrate_cycles(space) if on else (None, None)
        maps = tuple(c.map if c is not None else None for c in self.cycles)
        default = (PhaseMap(self.kset.stride_side), PhaseMap(self.kset.stride_front))
        self._maps = tuple(m or dm for m, dm in zip(maps, default, strict=True))
        self._setup()
        self._reset()

    @classmethod
    def from_files(cls, n: int, set_path: str | Path | None = None,
                   config_path: str | Path | None = None, enabled: bool = True) -> Display:
        """A display of the keyframe set at ``set_path`` with the layers of ``config_path``
        (defaults: the shipped files); ``enabled=False`` switches every layer off."""
        cfg = load_display_config(config_path)
        return cls(PoseSpace(load_keyframe_set(set_path)), n, cfg if enabled else cfg.off())

    # -- fixed tables ------------------------------------------------------------------------

    def _setup(self) -> None:
        skel = self.skel
        limbs = skel.limbs
        self.n_limbs = len(limbs)
        self.is_foot = np.array([lb.kind == "foot" for lb in limbs], dtype=bool)
        self.feet = np.flatnonzero(self.is_foot)
        self.clearance = skel.clearance()
        self.ends = np.array([lb.end for lb in limbs], dtype=int)
        self.uppers = np.array([lb.upper for lb in limbs], dtype=int)
        self.mids = np.array([lb.mid for lb in limbs], dtype=int)
        self.l1, self.l2 = ik.limb_lengths(skel, limbs)
        rest_q = np.tile([1.0, 0.0, 0.0, 0.0], (1, skel.n_joints, 1))
        rq, rp = world_pose(skel, np.array([[1.0, 0, 0, 0]]), np.zeros((1, 3)), rest_q)
        rest = point_positions(skel, rq, rp)[0]
        # how high each end joint sits above the floor when its contacts rest on it
        self.end_height = np.array([rest[lb.end, 1] - rest[list(lb.contacts), 1].min()
                                    for lb in limbs])
        # the points each limb owns (below its upper joint): the rest is the trunk
        members = []
        for lb in limbs:
            own = {lb.mid} | set(_subtree(skel, lb.mid))
            own |= {skel.n_joints + k for k, s in enumerate(skel.surface) if s.joint in own}
            members.append(sorted(own | set(lb.contacts)))
        self.members = members
        # the joints a lock sets: a foot's whole leg; a hand's arm, the hand as the keyframes
        self.limb_joints = [[lb.upper, lb.mid] + ([lb.end] if lb.kind == "foot" else [])
                            for lb in limbs]
        limb_points = set().union(*members) if members else set()
        self.trunk = np.array([p for p in range(len(skel.point_names)) if p not in limb_points])
        # what the body may not be lowered through: the trunk and every knee and elbow (IK
        # can lift a hand or a foot off the floor, not a knee)
        self.hard = np.union1d(self.trunk, self.mids).astype(int)
        self.contacts = [np.array(lb.contacts) for lb in limbs]
        # each contact's place in its end joint's frame (rest frames are aligned with S_r)
        self.contact_off = [rest[list(lb.contacts)] - rest[lb.end] for lb in limbs]
        # a foot's skin: its sole points and the capsules around its ankle and toe joints
        self.foot_skin = [np.array(list(limbs[k].contacts) + [limbs[k].end]
                                   + _subtree(skel, limbs[k].end)) for k in self.feet]
        self.pelvis_rest = rest[int(np.flatnonzero(skel.parents < 0)[0])]
        self.flinch_joints = {skel.index(j): w for j, w in self.cfg.flinch.weights.items()
                              if j in skel.names}
        self.arm_joints = [lb.upper for lb in limbs if lb.kind == "hand"]
        self.standing = {}
        for (dim_name, _), cyc in zip(CYCLE_AXES, self.cycles, strict=True):
            phases = self.cfg.settle.standing(dim_name)
            if cyc is not None and phases is not None:
                self.standing[dim_name] = np.unique(phases)

    def _reset(self) -> None:
        n, nl = self.n, self.n_limbs
        stride = self.cfg.stride
        cap = stride.max_cadence if self.cfg.enabled and stride.enabled else None
        self.animator = Animator(self.space, n, maps=self._maps, max_rate=cap)
        self._t: float | None = None
        self._prev_local: np.ndarray | None = None
        self._posed_by: PoseSpace | None = None  # the set whose pose is _prev_local
        self._flinch_x = np.zeros((n, 3))
        self._flinch_v = np.zeros((n, 3))
        self._impact_t = np.full(n, -np.inf)
        self._acting = np.zeros(n, dtype=bool)
        self.mode = np.zeros((n, nl), dtype=int)
        self.weight = np.zeros((n, nl))  # IK weight toward the lock
        self.progress = np.zeros((n, nl))  # of a release or a step
        self.duration = np.ones((n, nl))
        self.arc = np.zeros((n, nl))  # step height of the current step
        self.pivot = np.zeros((n, nl, 3))  # where a locked limb's landing contact stays
        self.pivot_off = np.zeros((n, nl, 3))  # that contact in the end joint's frame
        self.plant_gap = np.zeros((n, nl, 3))  # the keyframes' contact off the lock at landing
        self._end_r = np.tile(np.eye(3), (n, nl, 1, 1))  # the keyframe end joints now
        self.yaw = np.zeros((n, nl))  # heading of a locked foot
        self._prev_ends: np.ndarray | None = None
        self.settled = np.zeros(n, dtype=bool)
        self.sole_frozen = np.zeros((n, nl))  # a releasing limb's contact height at release
        self._drop = np.zeros(n)  # how far the hips sink below the support for the legs' reach
        self._dy: np.ndarray | None = None  # the root's offset off the rigid body, last update
        self._speed = np.zeros((n, nl))  # the keyframe end joints' horizontal speed
        self._sole_now = np.zeros((n, nl))
        self._shown: np.ndarray | None = None  # (N, P, 3) the points as last displayed
        self._shown_local: np.ndarray | None = None  # and the joints' rotations
        self._put_down = np.zeros((n, nl), dtype=bool)  # feet brought onto the floor, now
        self._shown_r: np.ndarray | None = None  # (N, L, 3, 3) and the end joints' in the world
        self.plant_r = np.tile(np.eye(3), (n, nl, 1, 1))  # a locked end joint's when it landed

    def continue_from(self, other: Display) -> None:
        """Go on from where ``other`` (of another keyframe set, same characters) is: the
        distance walked, the behaviour fades, the locks, the flinch and the last pose. What the
        new set changes shows at once: on the next update the joints it poses differently are
        not held to the joint speed limit."""
        corr, was = self.animator.correspondence, other.animator.correspondence
        corr.d_front, corr.d_side = was.d_front.copy(), was.d_side.copy()
        corr.shift = was.shift.copy()
        corr._rate = None if was._rate is None else was._rate.copy()
        weights = other.animator.weights
        if weights is not None and weights.shape[1] == len(self.kset.behaviors):
            self.animator.weights = weights.copy()
        same = other.skel.n_joints == self.skel.n_joints and other.n_limbs == self.n_limbs

        for name in _STATE + ("_posed_by",):
            value = getattr(other, name)
            if same or not isinstance(value, np.ndarray) or name.startswith("_flinch"):
                setattr(self, name, value.copy() if isinstance(value, np.ndarray) else value)

    # -- the update --------------------------------------------------------------------------

    def update(self, frame: BodyFrame) -> DisplayedPose:
        """The displayed pose of every character at ``frame.t`` (frames in time order)."""
        if frame.n != self.n:
            raise ValueError(f"this display has {self.n} characters, the frame {frame.n}")
        if self._t is not None and frame.t < self._t:
            self._reset()
        if self._t is not None and frame.t - self._t < MIN_DT:
            # the same moment again (a frame on a sample, a pose just taken over): posed as
            # it is now, nothing advances
            saved = self._save()
            pose = self._update(0.0, frame)
            self._restore(saved)
            return pose
        dt = 0.0 if self._t is None else frame.t - self._t
        self._t = frame.t
        return self._update(dt, frame)

    def _save(self) -> dict:
        corr = self.animator.correspondence
        state = {name: getattr(self, name) for name in _STATE + ("_posed_by",)}
        state = {k: v.copy() if isinstance(v, np.ndarray) else v for k, v in state.items()}
        state["corr"] = (corr.d_front.copy(), corr.d_side.copy(), corr.shift.copy(),
                         None if corr._rate is None else corr._rate.copy())
        w = self.animator.weights
        state["weights"] = None if w is None else w.copy()
        return state

    def _restore(self, state: dict) -> None:
        corr = self.animator.correspondence
        corr.d_front, corr.d_side, corr.shift, corr._rate = state.pop("corr")
        self.animator.weights = state.pop("weights")
        for name, value in state.items():
            setattr(self, name, value)

    def _update(self, dt: float, frame: BodyFrame) -> DisplayedPose:
        cfg = self.cfg
        b = behavior_indices(self.kset, frame.behavior)
        state = np.array([STATE_NAMES.index(s) for s in frame.state])
        quat = np.asarray(frame.quat, float)
        r = np.asarray(frame.r, float)
        rest = self._at_rest(frame, state, b) if cfg.enabled and cfg.settle.enabled else None
        if rest is not None:
            self._settle(dt, rest)
        local = self.animator.update(dt, frame.rdot, frame.theta, b)
        edited = None
        if self._posed_by is not None and self._posed_by is not self.space:
            # the last pose came from another set (a reloaded one): what this one changes
            # shows at once, the rest keeps its history
            q = self.animator.correspondence.coords(frame.theta)
            before = self.animator.blend(q, self.animator.weights, self._posed_by)
            edited = rot.angle_between(before, local) > 1e-9
        self._posed_by = self.space
        if not cfg.enabled:
            return self._pose(frame.t, local, quat, r, np.zeros((self.n, self.n_limbs), bool))
        force = np.zeros((self.n, 3)) if frame.force is None else np.asarray(frame.force, float)
        point = r if frame.point is None else np.asarray(frame.point, float)
        acting = np.linalg.norm(force, axis=1) > max(cfg.limits.impact_force, FORCE_EPS)
        self._impact_t = np.where(acting & ~self._acting, frame.t, self._impact_t)
        self._acting = acting
        if cfg.flinch.enabled:
            local = self._flinch(dt, local, quat, r, force, point)
        local = self._limit(dt, frame.t, local, self._prev_local, free=edited)
        self._prev_local = local
        if not cfg.ground.enabled:
            return self._pose(frame.t, local, quat, r, np.zeros((self.n, self.n_limbs), bool))
        return self._ground(dt, frame, state, b, local, quat, r, rest, edited)

    def _pose(self, t: float, local: np.ndarray, quat: np.ndarray, r: np.ndarray,
              planted: np.ndarray) -> DisplayedPose:
        wr, wp = world_pose(self.skel, quat, r, local)
        return DisplayedPose(t, self.skel, local, quat, r, wr, wp,
                             point_positions(self.skel, wr, wp), planted)

    # -- settle ------------------------------------------------------------------------------

    def _at_rest(self, frame: BodyFrame, state: np.ndarray, b: np.ndarray) -> np.ndarray:
        s = self.cfg.settle
        speed = np.hypot(frame.rdot[:, 0], frame.rdot[:, 2])
        tilt = tilt_angle(rot.to_matrix(np.asarray(frame.quat, float)))
        walking_b = self.cycles[1].behavior if self.cycles[1] is not None else 0
        return (state == UPRIGHT) & (b == walking_b) & (speed < s.rest_speed) & (
            tilt < s.rest_tilt)

    def _settle(self, dt: float, rest: np.ndarray) -> None:
        """Move resting characters' cycles toward the nearest standing phase."""
        corr = self.animator.correspondence
        cycles = corr.cycles()
        done = rest.copy()
        for k, ((dim_name, _), cyc) in enumerate(zip(CYCLE_AXES, self.cycles, strict=True)):
            if cyc is None or dim_name not in self.standing:
                continue
            targets = cyc.map.travel(self.standing[dim_name])  # fractions of the travel
            gaps = np.diff(np.append(targets, targets[0] + 1.0))
            rate = 0.5 * gaps.max() / self.cfg.settle.time
            u = cycles[:, k] - np.floor(cycles[:, k])
            d = np.mod(targets[None, :] - u[:, None] + 0.5, 1.0) - 0.5
            d = d[np.arange(self.n), np.argmin(np.abs(d), axis=1)]
            step = np.clip(d, -rate * dt, rate * dt)
            corr.shift[:, k] += np.where(rest, step, 0.0)
            done &= np.abs(d - step) < 1e-4
        self.settled = done

    # -- flinch ------------------------------------------------------------------------------

    def _flinch(self, dt: float, local: np.ndarray, quat: np.ndarray, r: np.ndarray,
                force: np.ndarray, point: np.ndarray) -> np.ndarray:
        """The spring, driven by the force's moment about the pelvis (in S_r), bends the
        trunk joints and swings the arms."""
        f = self.cfg.flinch
        inv = rot.conj(quat)
        f_r = rot.rotate(inv, force)
        lever = rot.rotate(inv, point - r) - self.pelvis_rest
        height = lever[:, 1]
        lever[:, 1] = np.where(height < 0.0, -1.0, 1.0) * np.maximum(np.abs(height), f.min_lever)
        tau = np.cross(lever, f_r)
        w = 2.0 * math.pi * f.frequency
        zeta = f.damping
        g = f.gain / _peak_per_velocity(w, zeta)
        steps = max(1, math.ceil(dt / FLINCH_SUBSTEP))
        h = dt / steps
        x, v = self._flinch_x, self._flinch_v
        for _ in range(steps):
            v = v + h * (g * tau - w * w * x - 2.0 * zeta * w * v)
            x = x + h * v
        self._flinch_x, self._flinch_v = x, v
        mag = np.linalg.norm(x, axis=1, keepdims=True)
        bend = x * (f.max_bend * np.tanh(mag / f.max_bend) / np.maximum(mag, 1e-12))
        if not np.any(mag > 1e-9):
            return local
        out = local.copy()
        for j, share in self.flinch_joints.items():
            out[:, j] = rot.mul(rot.exp(share * bend), out[:, j])
        for j in self.arm_joints:
            out[:, j] = rot.mul(rot.exp(f.arms * bend), out[:, j])
        return out

    # -- joint speed limit -------------------------------------------------------------------

    def _limit(self, dt: float, t: float, local: np.ndarray, prev: np.ndarray | None,
               free: np.ndarray | None = None) -> np.ndarray:
        """The keyframe pose ``local`` turned from ``prev`` no faster than
        ``max_joint_speed``, except just after an impact and for the joints ``free`` (N, J)
        (the feet's IK then follows the ground)."""
        lim = self.cfg.limits
        if prev is None or not lim.enabled:
            return local
        angle = rot.angle_between(prev, local)
        most = lim.max_joint_speed * dt
        exempt = ((t - self._impact_t) <= lim.impact_window)[:, None]
        if free is not None:
            exempt = exempt | free
        frac = np.where((angle > most) & ~exempt, most / np.maximum(angle, 1e-12), 1.0)
        if np.all(frac >= 1.0):
            return local
        return rot.slerp(prev, local, frac[..., None])

    # -- ground contact, locks and IK --------------------------------------------------------

    def _heights(self, points: np.ndarray) -> np.ndarray:
        """(N, P) how far each point's surface is above the floor."""
        return points[..., 1] - self.clearance

    def _ground(self, dt: float, frame: BodyFrame, state: np.ndarray, b: np.ndarray,
                local: np.ndarray, quat: np.ndarray, r: np.ndarray,
                rest: np.ndarray | None, edited: np.ndarray | None = None) -> DisplayedPose:
        g = self.cfg.ground
        skel = self.skel
        wr, wp = world_pose(skel, quat, r, local)
        h = self._heights(point_positions(skel, wr, wp))
        # the support if nothing is planted: the lowest part, of the trunk when lying
        lying = _smoothstep(tilt_angle(rot.to_matrix(quat)), g.lying_from, g.lying_to)
        hard_low = h[:, self.hard].min(axis=1)
        free_low = (1.0 - lying) * h.min(axis=1) + lying * hard_low
        # how high each limb's contact is: a foot's as if it stood flat, a hand's tip
        contact = np.stack([h[:, c].min(axis=1) for c in self.contacts], axis=1)
        sole = np.where(self.is_foot, wp[:, self.ends, 1] - self.end_height, contact)
        def support() -> np.ndarray:  # lying, the trunk rests on the floor whatever the limbs do
            return -((1.0 - lying) * self._support(free_low, hard_low, sole) + lying * hard_low)

        dy = support()
        ik_rows = np.zeros((self.n, self.n_limbs), dtype=bool)
        if self.cfg.feet.enabled:
            warped = self._warp(frame, wp[:, self.ends], wp[:, self.uppers], 1.0 - lying)
            ik_rows = np.linalg.norm(warped - wp[:, self.ends], axis=-1) > 1e-5
            self._step_locks(dt, frame, state, b, wr[:, self.ends], warped + dy[:, None, None] * UP,
                             contact + dy[:, None], sole + dy[:, None], rest, h + dy[:, None])
            dy = support()  # as the locks now hold
            if self._dy is not None:  # the root moves off the rigid body at a person's pace
                most = ROOT_RATE * dt
                dy = np.clip(dy, self._dy - most, self._dy + most)
            self._dy = dy
            ends = warped + dy[:, None, None] * UP
            room = np.maximum(0.0, hard_low + dy)  # how far the hard points are off the floor
            drop = self._reach(wp[:, self.uppers] + dy[:, None, None] * UP, ends, ik_rows, room)
            if self._dy is not None:  # the hips sink and rise at a person's pace
                most = DROP_RATE * dt
                drop = np.clip(drop, self._drop - most, self._drop + most)
            self._drop = drop
            dy = dy - drop
            # a foot off the floor keeps its height as the hips sink: its knee bends instead
            free = (1.0 - self.weight) * self.is_foot
            ends = ends - ((1.0 - free) * drop[:, None])[..., None] * UP
            ik_rows |= (free > 0.0) & (drop[:, None] > 1e-6)
        wp = wp + dy[:, None, None] * UP  # the keyframe pose on its root as displayed
        ik_rows |= self.weight > 0.0
        if ik_rows.any():
            local = self._solve_locks(local, wr, wp, quat, ends, ik_rows)
            wr, wp = world_pose(skel, quat, r + dy[:, None] * UP, local)
        root_p = r + dy[:, None] * UP
        for _ in range(CLAMP_PASSES):
            local, wr, wp = self._clamp_limbs(local, quat, root_p, wr, wp)
        on_feet = np.isin(state, (UPRIGHT, STANDING_UP))
        self._put_down = np.zeros((self.n, self.n_limbs), dtype=bool)
        if self.feet.size and on_feet.any():
            local, wr, wp = self._feet_down(local, quat, root_p, wr, wp, on_feet)
        if self.cfg.feet.enabled:
            local, wr, wp = self._hold_locks(local, quat, root_p, wr, wp)
        local, wr, wp = self._limit_free_limbs(dt, frame.t, local, quat, root_p, wr, wp,
                                               on_feet & (lying < 1.0), edited)
        self._shown_r = wr[:, self.ends]
        pts = point_positions(skel, wr, wp)
        # the lowest part touches the floor: nothing below it, nothing floating above it (a
        # locked limb that reaches its lock is on the floor already)
        sink = -self._heights(pts).min(axis=1)[:, None]
        planted = self.mode == PLANTED
        pts = pts + sink[..., None] * UP
        self._shown = pts
        return DisplayedPose(frame.t, skel, local, quat, root_p + sink * UP,
                             wr, wp + sink[..., None] * UP, pts, planted)

    def _limit_free_limbs(self, dt: float, t: float, local: np.ndarray, quat: np.ndarray,
                          root_p: np.ndarray, world_r: np.ndarray, world_p: np.ndarray,
                          on_feet: np.ndarray, edited: np.ndarray | None
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The pose as grounded turned from the last one shown no faster than
        ``max_joint_speed``, except just after an impact and in the joints ``edited`` (N, J)
        by a reloaded set: what the floor clamps and the letting go of locks ask of a falling
        or lying body at once comes over a few frames instead. Planted limbs follow their
        locks and a foot just put down stays there, their knees eased to the limit
        (:meth:`_ease_planted`); the ankle of a foot put down turns no faster either.
        ``on_feet`` (N,): characters whose hands the limit leaves in the floor are lifted out
        of it, that lift held to the limit again (the limit has the last word)."""
        prev, self._shown_local = self._shown_local, local
        if prev is None or not self.cfg.limits.enabled:
            return local, world_r, world_p
        local, world_r, world_p = self._ease_planted(dt, t, local, prev, quat, root_p,
                                                     world_r, world_p, edited)
        held = np.zeros((self.n, self.skel.n_joints), dtype=bool) if edited is None else (
            edited.copy())  # what a reloaded set changes shows at once here too
        for k, joints in enumerate(self.limb_joints):
            held[:, joints] |= (self.mode[:, k] == PLANTED)[:, None]
            held[:, joints[:2]] |= self._put_down[:, k, None]  # its ankle turns no faster
        out = self._limit(dt, t, local, prev, free=held)
        if out is not local:
            world_r, world_p = world_pose(self.skel, quat, root_p, out)
            # on its feet (not lying), a hand the limit leaves in the floor is lifted out of
            # it (not the body off its feet), within the limit: what a lift asks beyond it,
            # the next pass lifts again
            hands = on_feet[:, None] & ~self.is_foot[None, :]
            for _ in range(CLAMP_PASSES):
                out, world_r, world_p = self._clamp_limbs(out, quat, root_p, world_r, world_p,
                                                          hands)
                last = self._limit(dt, t, out, prev, free=held)
                if last is out:
                    break
                out = last
                world_r, world_p = world_pose(self.skel, quat, root_p, out)
        self._shown_local = out
        return out, world_r, world_p

    def _ease_planted(self, dt: float, t: float, local: np.ndarray, prev: np.ndarray,
                      quat: np.ndarray, root_p: np.ndarray, world_r: np.ndarray,
                      world_p: np.ndarray, edited: np.ndarray | None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Planted limbs and feet just put down whose knee (elbow) would turn faster than
        ``max_joint_speed`` keep it to the limit: near full stretch the IK's knee angle runs
        away for a millimetre of reach (a planted leg snaps straight as the body walks off
        its foot). The end joint's target is drawn along the limb to where the limited knee
        reaches, the hip points the limb at it and the foot keeps its turn: at most
        ``EASE_MAX`` off the lock, not a knee pop (farther, the IK keeps its way)."""
        limited = self._limit(dt, t, local, prev, free=edited)
        if limited is local:
            return local, world_r, world_p
        off = self.skel.offsets
        reach = np.linalg.norm(off[self.mids] + rot.rotate(limited[:, self.mids],
                                                           off[self.ends]), axis=-1)
        a, c = world_p[:, self.uppers], world_p[:, self.ends]
        span = np.linalg.norm(c - a, axis=-1)
        go = ((self.mode == PLANTED) | self._put_down) & (np.abs(reach - span) < EASE_MAX) & (
            rot.angle_between(limited[:, self.mids], local[:, self.mids]) > 1e-9)
        if not go.any():
            return local, world_r, world_p
        rows = np.argwhere(go)
        i, k = rows[:, 0], rows[:, 1]
        target = a + (c - a) * (reach / np.maximum(span, 1e-12))[..., None]
        turn = world_r[i, self.ends[k]]
        local = local.copy()
        local[i, self.mids[k]] = limited[i, self.mids[k]]  # the IK then only swings the hip
        world_r, world_p = world_pose(self.skel, quat, root_p, local)
        local = ik.solve(self.skel, self.skel.limbs, local, world_r, world_p, rows,
                         target[i, k], turn, np.ones(len(rows), dtype=bool))
        return (local, *world_pose(self.skel, quat, root_p, local))

    def _support(self, free_low: np.ndarray, hard_low: np.ndarray, sole: np.ndarray
                 ) -> np.ndarray:
        """Height (N,) of what the body stands on: blends from the lowest part to the locked
        limbs' contacts as their locks take hold (the highest locked one touches; IK lowers
        the others onto the floor), never lowering the trunk, a knee or an elbow (``hard_low``)
        through the floor. A limb letting go counts at the height it had then, fading with its
        lock, so the body does not follow it up."""
        w = self.weight
        on = w > 0.0
        if not on.any():
            return free_low
        sole = np.where(self.mode == MOVING, self.sole_frozen, sole)
        low = np.where(on, sole, np.inf).min(axis=1, keepdims=True)
        eff = np.where(on, w * sole + (1.0 - w) * low, -np.inf).max(axis=1)
        planted = np.minimum(np.where(np.isfinite(eff), eff, free_low), hard_low)
        most = w.max(axis=1)
        return most * planted + (1.0 - most) * free_low

    def _warp(self, frame: BodyFrame, ends: np.ndarray, uppers: np.ndarray, upright: np.ndarray
              ) -> np.ndarray:
        """Feet placed for strides longer than the keyframes': past the cadence cap the cycle
        slows, so each leg swings wider at the hip, its reach along the direction of travel
        grown by the speed over what the capped cycle covers (the stance foot keeps pace with
        the ground). The hip-to-ankle distance stays the keyframes', and so do the knees.
        ``upright`` (N,) in [0, 1] fades it out as the body tips over."""
        s = self.cfg.stride
        if not s.enabled or not self.feet.size:
            return ends
        exc, ezc = heading_frame(-frame.theta[:, 1])
        out = ends.copy()
        for axis, m in zip((exc, ezc), self._maps, strict=True):
            speed = np.abs(np.sum(axis * frame.rdot, axis=1))
            k = 1.0 + (np.maximum(1.0, speed / (s.max_cadence * m.stride)) - 1.0) * upright
            if not np.any(k > 1.0):
                continue
            v = (out - uppers)[:, self.feet]  # (N, F, 3) hip to ankle
            a = axis[:, None, :]
            x = np.sum(v * a, axis=-1)
            y = v[..., 1]
            reach = np.sqrt(x * x + y * y)
            x2 = np.clip(k[:, None] * x, -WARP_REACH * reach, WARP_REACH * reach)
            y2 = -np.sqrt(np.maximum(reach * reach - x2 * x2, 0.0))
            out[:, self.feet] = uppers[:, self.feet] + v + (x2 - x)[..., None] * a + (
                (y2 - y)[..., None] * UP)
        return out

    def _step_locks(self, dt: float, frame: BodyFrame, state: np.ndarray, b: np.ndarray,
                    end_r: np.ndarray, ends: np.ndarray, contact: np.ndarray, sole: np.ndarray,
                    rest: np.ndarray | None, heights: np.ndarray) -> None:
        """Advance each limb's lock: plant, hold, release when lifted, step when forced.

        ``end_r`` (N, L, 3, 3) and ``ends`` (N, L, 3): the keyframe end joints on the ground;
        ``contact`` and ``sole`` (N, L) their contacts' heights above the floor (``sole``: a
        foot's as if it stood flat); ``heights`` (N, P) every point's.
        """
        ft = self.cfg.feet
        n, nl = self.n, self.n_limbs
        first = self._prev_ends is None
        if first:
            self._speed = np.zeros((n, nl))
        elif dt > 0.0:
            self._speed = np.linalg.norm((ends - self._prev_ends)[..., [0, 2]], axis=-1) / dt
        speed = self._speed
        if dt > 0.0 or self._prev_ends is None:
            self._prev_ends = ends
        self._sole_now = sole
        self._end_r = end_r
        sole_up = end_r[..., 1, 1]  # the sole's normal, vertical part
        allowed = np.ones((n, nl), dtype=bool)
        allowed[:, self.feet] = (sole_up[:, self.feet] > math.cos(ft.foot_tilt)) & self._stance(
            frame, state, b)
        # hands carry the body only while it stands up (lying, they are just kept out of the
        # floor; upright, they never reach it)
        allowed[:, ~self.is_foot] = ft.hands & (state == STANDING_UP)[:, None]
        can_plant = allowed & (contact < ft.plant_height) & (speed < ft.plant_speed)
        lifted = ~allowed | (contact > ft.lift_height)
        # releases and steps run their course, then the limb is free
        moving = self.mode == MOVING
        self.progress = np.where(moving, self.progress + dt / self.duration, self.progress)
        self.mode[moving & (self.progress >= 1.0)] = FREE
        # plant: lock the end joint where it is, its contact on the floor
        new = (self.mode == FREE) & can_plant
        settled = np.zeros(n, bool) if rest is None else rest & self.settled
        if new.any():
            # the contact that touches first stays where it lands: the foot rolls onto the
            # floor about it (heel strike), it does not slide
            for k in range(nl):
                rows = np.flatnonzero(new[:, k])
                if not rows.size:
                    continue
                touch = np.argmin(heights[np.ix_(rows, self.contacts[k])], axis=1)
                off = self.contact_off[k][touch]
                kf = ends[rows, k] + np.einsum("nab,nb->na", end_r[rows, k], off)
                # where it was last seen: it stays there from the first moment (stepping in
                # at rest, where the keyframes stand)
                at = kf.copy()
                if self._shown is not None:
                    seen = ~settled[rows]
                    at[seen] = self._shown[rows[seen], self.contacts[k][touch[seen]]]
                at[:, 1] = 0.0
                self.pivot[rows, k] = at
                self.plant_r[rows, k] = (end_r[rows, k] if self._shown_r is None
                                         else self._shown_r[rows, k])
                self.plant_gap[rows, k] = (kf - at) * FLOOR
                self.pivot_off[rows, k] = off
            self.yaw[new] = _heading(end_r[new])
            self.mode[new] = PLANTED
        planted = self.mode == PLANTED
        ramp = np.inf if first else dt / ft.plant_time  # standing from the start: no blend
        self.weight = np.where(planted, np.minimum(1.0, self.weight + ramp), self.weight)
        # release when the keyframes lift it
        self._start(planted & lifted, ft.release_time, 0.0)
        # step when it drifts or twists too far from where the keyframes put it
        planted = self.mode == PLANTED
        self._roll_over(planted)
        # how far the keyframes' contact has moved from the lock since it landed (settled,
        # how far the lock is from where the keyframes stand)
        held = ends + np.einsum("nlab,nlb->nla", end_r, self.pivot_off)
        held = held - np.where(settled[:, None, None], 0.0, self.plant_gap)
        drift = np.linalg.norm((self.pivot - held)[..., [0, 2]], axis=-1)
        twist = np.abs(_wrap(self.yaw - _heading(end_r))) * self.is_foot
        limit = np.full((n, nl), ft.max_drift)
        limit[settled] = self.cfg.settle.step_in
        self._force_steps(planted & ((drift > limit) | (twist > ft.max_twist)), drift)
        self._update_weights()

    def _roll_over(self, planted: np.ndarray) -> None:
        """Locked feet roll over their soles (heel to toe): where the keyframes turn a foot so
        that another of its contacts comes lower than the one it stands on, that one takes over
        where it is, and the foot turns about it, instead of being pushed into the floor (and
        its straight leg folded at the knee to lift it out)."""
        rows = np.argwhere(planted & self.is_foot[None])
        if not len(rows):
            return
        turn = self._lock_turn(self.weight)
        for k in np.unique(rows[:, 1]):
            i = rows[rows[:, 1] == k, 0]
            rel = self.contact_off[k][None] - self.pivot_off[i, k][:, None]  # (M, C, 3)
            now = np.einsum("mab,mcb->mca", turn[i, k], rel)
            low = np.argmin(now[..., 1], axis=1)
            m = np.arange(len(i))
            go = now[m, low, 1] < -ROLL_EPS
            if not go.any():
                continue
            i, low, m = i[go], low[go], m[go]
            shift = now[m, low]
            seen = np.einsum("mab,mb->ma", self._end_r[i, k], rel[m, low])
            self.pivot[i, k] += shift * FLOOR
            self.plant_gap[i, k] += (seen - shift) * FLOOR  # the drift goes on as it was
            self.pivot_off[i, k] = self.contact_off[k][low]

    def _update_weights(self) -> None:
        moving = self.mode == MOVING
        self.weight = np.where(moving, 1.0 - _smoothstep(self.progress, 0.0, 1.0), self.weight)
        self.weight[self.mode == FREE] = 0.0

    def _stance(self, frame: BodyFrame, state: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(N, F) whether each foot may carry the body: while walking along a cycle, only the
        cycle's stance foot; otherwise any foot."""
        ok = np.ones((self.n, len(self.feet)), dtype=bool)
        s = self.cfg.stride
        if not s.enabled:
            return ok
        exc, ezc = heading_frame(-frame.theta[:, 1])
        speeds = np.column_stack([np.sum(exc * frame.rdot, axis=1),
                                  np.sum(ezc * frame.rdot, axis=1)])
        q = self.animator.correspondence.coords(frame.theta)
        dominant = np.argmax(np.abs(speeds), axis=1)
        for k, cyc in enumerate(self.cycles):
            if cyc is None:
                continue
            on = ((dominant == k) & (np.abs(speeds[:, k]) > s.walk_speed) & (state == UPRIGHT)
                  & (b == cyc.behavior))
            if on.any():
                dim = self.kset.dims[cyc.dim]
                ok[on] = cyc.stance_at((q[on, cyc.dim] - dim.lo) / dim.span)
        return ok

    def _start(self, which: np.ndarray, duration: float, arc: float) -> None:
        """Begin releasing the limbs ``which`` (N, L): from the lock back to the keyframes."""
        if not which.any():
            return
        self.mode[which] = MOVING
        self.sole_frozen[which] = self._sole_now[which]
        self.progress[which] = 0.0
        self.duration[which] = duration
        self.arc[which] = arc

    def _force_steps(self, forced: np.ndarray, drift: np.ndarray | None = None) -> None:
        """Planted limbs that must let go on the floor step to where the keyframes put them.
        Of a character's feet one steps at a time (the one farthest off), unless a foot cannot
        be reached at all (``drift`` None: it steps at once)."""
        forced = forced & (self.mode == PLANTED)
        if drift is not None and forced.any():
            feet = self.feet
            busy = (self.mode[:, feet] == MOVING).any(axis=1)
            f = forced[:, feet] & ~busy[:, None]
            pick = np.argmax(np.where(f, drift[:, feet], -np.inf), axis=1)
            keep = np.zeros_like(f)
            rows = np.flatnonzero(f.any(axis=1))
            keep[rows, pick[rows]] = True
            forced[:, feet] = keep
        self._start(forced, self.cfg.feet.step_time, self.cfg.feet.step_height)

    def _lock_turn(self, weight: np.ndarray | float) -> np.ndarray:
        """(N, L, 3, 3) how each end joint turns under its lock: a foot toward flat (its
        locked heading) by ``weight``, from as it was shown when it landed while planted
        (so landing turns nothing at once), from the keyframes' while it lets go; a hand as
        the keyframes turn it."""
        yaw = self.yaw
        flat = np.stack([np.cos(0.5 * yaw), np.zeros_like(yaw), np.sin(0.5 * yaw),
                         np.zeros_like(yaw)], axis=-1)
        w = np.broadcast_to(np.asarray(weight, float), yaw.shape)[..., None]
        start = np.where((self.mode == PLANTED)[..., None, None], self.plant_r, self._end_r)
        turn = rot.to_matrix(rot.slerp(rot.from_matrix(start), flat, w))
        return np.where(self.is_foot[None, :, None, None], turn, self._end_r)

    def _locked(self, turn: np.ndarray) -> np.ndarray:
        """(N, L, 3) where the end joints are when their landing contacts stay put and they
        turn by ``turn``."""
        return self.pivot - np.einsum("nlab,nlb->nla", turn, self.pivot_off)

    def _lock_targets(self, ends: np.ndarray) -> np.ndarray:
        """(N, L, 3) where each end joint goes: from the keyframes toward its lock by the
        lock's weight, lifted along a step's arc. A planting limb's landing contact stays
        where it landed from the first moment (the foot rolls onto the floor about it, it does
        not slide in): only its height blends into the lock, from above the floor."""
        arc = np.where(self.mode == MOVING,
                       self.arc * np.sin(math.pi * np.clip(self.progress, 0.0, 1.0)), 0.0)
        locked = self._locked(self._lock_turn(self.weight))
        off = ends - locked
        off = np.where((self.mode == PLANTED)[..., None], np.maximum(off * UP, 0.0), off)
        return locked + (1.0 - self.weight[..., None]) * off + arc[..., None] * UP

    def _reach(self, hips: np.ndarray, ends: np.ndarray, warped: np.ndarray, room: np.ndarray
               ) -> np.ndarray:
        """How far (N,) to lower the root, at most ``max_pelvis_drop`` and never putting the
        trunk, a knee or an elbow through the floor (``room`` (N,)), so that locked limbs reach
        their locks and ``warped`` (N, L) ones their longer strides; a locked limb that cannot
        be reached even so steps at once."""
        most = np.minimum(self.cfg.ground.max_pelvis_drop, room)[:, None]
        target = self._lock_targets(ends)
        reach = self._hard_reach()[None, :]
        dh = np.linalg.norm((target - hips)[..., [0, 2]], axis=-1)
        need = hips[..., 1] - target[..., 1] - np.sqrt(np.maximum(reach * reach - dh * dh, 0.0))
        on = self.weight > 0.0
        fail = on & ((dh >= reach) | (need > most + 1e-9))
        if fail.any():
            self._force_steps(fail)
            self._update_weights()
        return np.minimum(np.maximum(np.where((on | warped) & ~fail, need, 0.0), 0.0),
                          most).max(axis=1)

    def _solve_locks(self, local: np.ndarray, world_r: np.ndarray, world_p: np.ndarray,
                     quat: np.ndarray, ends: np.ndarray, which: np.ndarray) -> np.ndarray:
        """Two-bone IK of the limbs ``which`` (N, L) toward their locks, from the pose
        ``world_r``/``world_p`` on its final root; feet turn flat as they lock."""
        letgo = which & (self.mode == MOVING) & (self.arc == 0.0)
        rows = np.argwhere(which & ~letgo)
        i, k = rows[:, 0], rows[:, 1]
        target = self._lock_targets(ends)[i, k]
        turn = self._lock_turn(self.weight)[i, k]
        roll = self.is_foot[k] & (self.weight[i, k] > 0.0)
        if roll.any():
            j = np.flatnonzero(roll)
            target[j], turn[j] = self._roll(world_p[i[j], self.uppers[k[j]]], target[j],
                                            turn[j], self.pivot_off[i[j], k[j]],
                                            self._hard_reach()[k[j]])
        out = ik.solve(self.skel, self.skel.limbs, local, world_r, world_p, rows, target,
                       turn, self.is_foot[k])
        if letgo.any():
            out = self._let_go(out, world_r, world_p, ends, letgo)
        return out

    def _let_go(self, local: np.ndarray, world_r: np.ndarray, world_p: np.ndarray,
                ends: np.ndarray, which: np.ndarray) -> np.ndarray:
        """Limbs ``which`` (N, L) letting go of their locks: the joints turn from the lock's
        solution to the keyframes' by the lock's weight. (Blending the targets instead can
        pass the end under the hip when the body has moved past the lock, folding the knee
        shut and swinging the leg about it.)"""
        rows = np.argwhere(which)
        i, k = rows[:, 0], rows[:, 1]
        skel, limbs = self.skel, self.skel.limbs
        foot = self.is_foot[k]
        free = ik.solve(skel, limbs, local, world_r, world_p, rows, ends[i, k],
                        self._end_r[i, k], foot)
        turn = self._lock_turn(self.weight)
        held = ik.solve(skel, limbs, local, world_r, world_p, rows,
                        self._locked(turn)[i, k], turn[i, k], foot)
        w = self.weight[i, k][:, None]
        out = local.copy()
        for j in (self.uppers[k], self.mids[k], self.ends[k]):
            out[i, j] = rot.slerp(free[i, j], held[i, j], w)
        return out

    def _hard_reach(self) -> np.ndarray:
        """(L,) how far each limb reaches."""
        return (self.l1 + self.l2) * ik.REACH

    @staticmethod
    def _roll(hips: np.ndarray, ankle: np.ndarray, turn: np.ndarray, off: np.ndarray,
              reach: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Locked feet (M rows) whose ankle target is out of the leg's reach roll about their
        landing contact (the heel lifts, as a foot pushing off does) just far enough that it
        is in reach, instead of the leg pulling the foot off its place. ``off`` (M, 3) is the
        contact in the foot's frame, ``turn`` (M, 3, 3) the foot's world rotation. Returns the
        ankle targets and rotations."""
        contact = ankle + np.einsum("mab,mb->ma", turn, off)
        rho = np.linalg.norm(off, axis=1)
        to_hip = hips - contact
        dist = np.linalg.norm(to_hip, axis=1)
        go = (np.linalg.norm(ankle - hips, axis=1) > reach) & (dist < reach + rho) & (
            dist > 1e-9) & (rho > 1e-9)
        if not go.any():
            return ankle, turn
        u = to_hip / np.maximum(dist, 1e-12)[:, None]
        # the ankles rho from the contact and reach from the hip lie on a circle about the
        # contact-hip line: the nearest of them to the target
        a = (dist * dist + rho * rho - reach * reach) / (2.0 * np.maximum(dist, 1e-12))
        radius = np.sqrt(np.maximum(rho * rho - a * a, 0.0))
        v = ankle - contact
        v = v - np.sum(v * u, axis=1, keepdims=True) * u
        vn = np.linalg.norm(v, axis=1, keepdims=True)
        new = contact + a[:, None] * u + radius[:, None] * v / np.maximum(vn, 1e-12)
        go &= vn[:, 0] > 1e-9
        swing = rot.to_matrix(rot.between(ankle - contact, new - contact))
        return (np.where(go[:, None], new, ankle),
                np.where(go[:, None, None], swing @ turn, turn))

    def _hold_locks(self, local: np.ndarray, quat: np.ndarray, root_p: np.ndarray,
                    world_r: np.ndarray, world_p: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Planted limbs whose landing contact the layers since the IK moved along the floor
        (keeping a limb out of the floor turns it about its knee) are moved back over their
        place, turned as they are (so no part of them goes lower): a planted foot does not
        slide."""
        ends, pts = world_p[:, self.ends], world_r[:, self.ends]
        contact = ends + np.einsum("nlab,nlb->nla", pts, self.pivot_off)
        err = (self.pivot - contact) * FLOOR
        rows = np.argwhere((self.mode == PLANTED) & (np.linalg.norm(err, axis=-1) > 1e-5))
        if len(rows) == 0:
            return local, world_r, world_p
        i, k = rows[:, 0], rows[:, 1]
        local = ik.solve(self.skel, self.skel.limbs, local, world_r, world_p, rows,
                         ends[i, k] + err[i, k], pts[i, k], np.ones(len(rows), dtype=bool))
        return (local, *world_pose(self.skel, quat, root_p, local))

    def _feet_down(self, local: np.ndarray, quat: np.ndarray, root_p: np.ndarray,
                   world_r: np.ndarray, world_p: np.ndarray, which: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Characters ``which`` (N,) stand or get up on their feet: where both feet hover
        above the floor, the lower one is brought down onto it (then kept out of it)."""
        h = self._heights(point_positions(self.skel, world_r, world_p))
        gap = np.stack([h[:, self.foot_skin[k]].min(axis=1) for k in range(len(self.feet))],
                       axis=1)
        low = np.argmin(gap, axis=1)
        lift = gap[np.arange(self.n), low]
        go = which & (lift > FEET_DOWN_MIN)
        if not go.any():
            return local, world_r, world_p
        i = np.flatnonzero(go)
        rows = np.column_stack([i, self.feet[low[i]]])
        self._put_down[rows[:, 0], rows[:, 1]] = True
        target = world_p[i, self.ends[rows[:, 1]]] - lift[i, None] * UP
        local = ik.solve(self.skel, self.skel.limbs, local, world_r, world_p, rows, target)
        world_r, world_p = world_pose(self.skel, quat, root_p, local)
        return self._clamp_limbs(local, quat, root_p, world_r, world_p)

    def _tilt_ends(self, local: np.ndarray, quat: np.ndarray, root_p: np.ndarray,
                   world_r: np.ndarray, world_p: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Feet whose heel or toe tip reaches below the floor turn up about the ankle just so
        far that it is on it (at most ``MAX_TILT``), as a foot meets the ground:
        lifting the ankle of a nearly straight leg instead would fold the knee a long way for
        a few centimetres (the knee snaps). What the turn cannot lift is left to the limb's
        lift."""
        pts = point_positions(self.skel, world_r, world_p)
        h = self._heights(pts)
        changed = False
        for k in self.feet:
            sole, end, mid = self.contacts[k], self.ends[k], self.mids[k]
            if len(sole) < 2:
                continue
            hs = np.sort(h[:, sole], axis=1)
            low = sole[np.argmin(h[:, sole], axis=1)]
            # the deepest sole point rises to the floor, or level with the next one: what
            # the turn leaves (both in the floor) is the lift's; where two are equally deep
            # nothing turns, so the turn never flips from heel to toe
            rise = np.clip(np.minimum(-hs[:, 0], hs[:, 1] - hs[:, 0]), 0.0, None)
            axis = world_r[:, end][:, :, 0] * FLOOR  # the foot's own lateral axis, levelled
            norm = np.linalg.norm(axis, axis=1)
            fade = _smoothstep(norm, 0.3, 0.6)  # a foot on its side does not pitch
            rows = np.flatnonzero((rise > 1e-6) & (fade > 0.0))
            if not rows.size:
                continue
            axis = axis[rows] / norm[rows, None]
            v = pts[rows, low[rows]] - world_p[rows, end]
            along = np.sum(v * axis, axis=1, keepdims=True) * axis
            perp = v - along
            cy, sy = perp[:, 1], np.cross(axis, perp)[:, 1]  # y(phi) = along_y + cy cos + sy sin
            radius = np.hypot(cy, sy)
            phase = np.arctan2(sy, cy)
            want = np.clip((v[:, 1] + rise[rows] - along[:, 1]) / np.maximum(radius, 1e-12),
                           -1.0, 1.0)
            phi = _wrap(np.stack([phase + np.arccos(want), phase - np.arccos(want)]))
            phi = phi[np.argmin(np.abs(phi), axis=0), np.arange(len(rows))]
            phi = np.clip(phi, -MAX_TILT, MAX_TILT) * fade[rows]
            swing = np.column_stack([np.cos(0.5 * phi), np.sin(0.5 * phi)[:, None] * axis])
            turn = rot.to_matrix(swing) @ world_r[rows, end]
            q = rot.from_matrix(np.swapaxes(world_r[rows, mid], -1, -2) @ turn)
            old = local[rows, end]
            local = local.copy() if not changed else local
            local[rows, end] = np.where(np.sum(q * old, axis=1, keepdims=True) < 0.0, -q, q)
            changed = True
        if not changed:
            return local, world_r, world_p
        return (local, *world_pose(self.skel, quat, root_p, local))

    def _clamp_limbs(self, local: np.ndarray, quat: np.ndarray, root_p: np.ndarray,
                     world_r: np.ndarray, world_p: np.ndarray, which: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Lift every limb (of ``which`` (N, L), default all) that reaches below the floor
        just onto it: first by turning its foot up about the ankle (:meth:`_tilt_ends`), then
        by its end (a toe, a hand), or, where its knee or elbow is what sinks, by swinging it
        up about the hip or shoulder. Returns the pose after."""
        if which is None:
            local, world_r, world_p = self._tilt_ends(local, quat, root_p, world_r, world_p)
        h = self._heights(point_positions(self.skel, world_r, world_p))
        pen = np.stack([np.maximum(0.0, -h[:, m].min(axis=1)) for m in self.members], axis=1)
        rows = np.argwhere((pen > 1e-5) & (True if which is None else which))
        if len(rows) == 0:
            return local, world_r, world_p
        i, k = rows[:, 0], rows[:, 1]
        mids = self.mids[k]
        a, m, e = world_p[i, self.uppers[k]], world_p[i, mids], world_p[i, self.ends[k]]
        lift = pen[i, k]
        by_mid = -h[i, mids] >= lift - 1e-9
        swing = rot.between(m - a, m + lift[:, None] * UP - a)
        target = np.where(by_mid[:, None], a + rot.rotate(swing, e - a), e + lift[:, None] * UP)
        local = ik.solve(self.skel, self.skel.limbs, local, world_r, world_p, rows, target)
        return (local, *world_pose(self.skel, quat, root_p, local))


# what :meth:`Display.continue_from` carries over (besides the correspondence)
_STATE = ("_t", "_prev_local", "_flinch_x", "_flinch_v", "_impact_t",
          "_acting", "mode", "weight", "progress", "duration", "arc", "pivot", "pivot_off",
          "plant_gap", "yaw", "_prev_ends", "_speed", "settled", "sole_frozen", "_drop", "_dy",
          "_shown", "_shown_local", "_shown_r", "plant_r")


def _subtree(skel: Skeleton, j: int) -> list[int]:
    out, todo = [], [j]
    while todo:
        k = todo.pop()
        kids = [int(c) for c in np.flatnonzero(skel.parents == k)]
        out += kids
        todo += kids
    return out


def _heading(m: np.ndarray) -> np.ndarray:
    """The twist about the vertical (rad) of world rotations (..., 3, 3): 2 atan2(q_y, q_w)."""
    return 2.0 * np.arctan2(m[..., 0, 2] - m[..., 2, 0],
                            1.0 + m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2])


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.mod(a + np.pi, 2.0 * np.pi) - np.pi


def _smoothstep(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    u = np.clip((np.asarray(x, float) - lo) / (hi - lo), 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _peak_per_velocity(w: float, zeta: float) -> float:
    """The largest displacement of x'' + 2 zeta w x' + w^2 x = 0 started at x = 0, x' = 1."""
    wd = w * math.sqrt(1.0 - zeta * zeta)
    tp = math.atan2(wd, zeta * w) / wd
    return math.exp(-zeta * w * tp) * math.sin(wd * tp) / wd
