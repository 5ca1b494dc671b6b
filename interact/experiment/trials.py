"""Running trials: many characters in one world, batches over processes or a cluster.

A batch is one seed's trials: one world with a character per trial, placed ``spacing``
apart with character contacts off, so no two ever touch and each reacts only to its own
push (the physics of one character does not depend on the others). Each character is
placed and turned as its trial drew, takes its one push, and is watched at the protocol's
frame rate until it has been at rest for ``rest_hold`` (upright and still) or ``window``
seconds have passed since the push. Only sim's public API is used.

What is kept of a trial is split in two: :class:`Seen`, what a viewer sees (the displayed
joints' world positions, per frame), which is all the observer gets, and :class:`Hidden`,
the rigid-body state, controller state and behaviour, for the motion patterns and the
contact sheets.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, replace

import numpy as np

from common.errors import UserError
from interact.experiment.design import Condition, Protocol, TrialSpec, draw_trial
from interact.experiment.patterns import STILL, AnimationLabeler
from interact.experiment.viewer import DisplayedJoints
from sim.config import SimConfig
from sim.correspondence import Correspondence, behavior_indices
from sim.impacts import Impact
from sim.state import BEHAVIOR_NAMES, UPRIGHT
from sim.world import World

LABEL_EVERY = 3  # frames between evaluations of the dominant animation (10 Hz at 30 fps)
CONNECT_TIMEOUT_S = 10.0  # for a cluster's scheduler to answer


@dataclass
class Seen:
    """What a viewer sees of a trial: joint world positions (F, J, 3) at ``fps``, the first
    frame at t = 0 (the character standing before the push), posed by the keyframe set
    ``keyframes`` (a file or a shipped set's name, as given; None: the shipped default),
    which the contact sheet and the study pose with too."""

    fps: float
    joints: np.ndarray
    joint_names: tuple[str, ...]
    keyframes: str | None


@dataclass
class Hidden:
    """What a viewer does not see: per frame, the rigid-body state, the controller state
    and the behaviour (indices into sim.state's names), and the push."""

    t: np.ndarray  # (F,)
    r: np.ndarray  # (F, 3)
    quat: np.ndarray  # (F, 4)
    rdot: np.ndarray  # (F, 3)
    theta: np.ndarray  # (F, 3)
    state: np.ndarray  # (F,)
    behavior: np.ndarray  # (F,)
    animation: np.ndarray  # (F,) the dominant animation (patterns.AnimationLabeler)
    force: np.ndarray  # (F, 3) the external force on the character (the push)
    point: np.ndarray  # (F, 3) where it acts


@dataclass
class TrialRecord:
    spec: TrialSpec
    seen: Seen
    hidden: Hidden
    rest_after: float | None  # s from the push to the start of the final rest, or None


def trial_specs(cfg: SimConfig, proto: Protocol, seeds: Sequence[int],
                conditions: Sequence[Condition], grid: Sequence[Condition]
                ) -> list[list[TrialSpec]]:
    """One batch of trials per seed, one trial per condition."""
    index = {c: i for i, c in enumerate(grid)}
    return [[draw_trial(proto, seed, index[c], c, cfg.impacts, cfg.character.height)
             for c in conditions] for seed in seeds]


def run_batch(cfg: SimConfig, proto: Protocol, specs: Sequence[TrialSpec],
              keyframes: str | None = None) -> list[TrialRecord]:
    """Simulate the trials ``specs`` side by side in one world and record them, seen
    through the keyframe set ``keyframes`` (default: the shipped one)."""
    watch = proto.trials
    cfg = replace(cfg, world=replace(cfg.world, spacing=watch.spacing,
                                     character_contacts=False))
    n = len(specs)
    world = World(cfg, n)
    start = world.state().r.copy()
    start[:, [0, 2]] += np.array([s.offset for s in specs])
    world.place(np.arange(n), start, np.array([s.heading for s in specs]))
    duration = cfg.impacts.duration
    for i, s in enumerate(specs):
        world.schedule_impact(Impact(at=s.push_time, force=s.force, duration=duration, h=s.h,
                                     pos_deg=s.pos, dir_deg=s.dir, id=i))
    viewer = DisplayedJoints(n, keyframes)
    labeler = AnimationLabeler(viewer.space)
    correspondence = Correspondence(viewer.space.kset, n)
    behavior_map = behavior_indices(viewer.space.kset, BEHAVIOR_NAMES)
    push_start = np.array([s.push_time for s in specs])
    push_end = push_start + duration
    deadline = push_end + watch.window
    k = cfg.controller
    rest_since = np.full(n, np.nan)
    rested = np.full(n, np.nan)  # when each trial's final rest began (NaN: it never rested)
    end = np.full(n, -1)  # last frame of each trial, once it is over
    frames: list[tuple] = []
    steps_per_frame = 1.0 / (watch.fps * world.dt)
    step = 0
    t_last = 0.0
    while (end < 0).any():
        target = int(round(len(frames) * steps_per_frame))
        while step < target:
            world.step()
            step += 1
        s = world.state()
        q = correspondence.update(s.time - t_last, s.rdot, s.theta)
        t_last = s.time
        if len(frames) % LABEL_EVERY == 0:  # the labels are held between evaluations
            anim = np.full(n, STILL, dtype=np.int8)
            pushed = np.flatnonzero(s.time >= push_start)
            if len(pushed):
                anim[pushed] = labeler(q[pushed], behavior_map[s.behavior[pushed]])
        force, point = world.applied_force.copy(), world.applied_point.copy()
        frames.append((s.time, viewer(s, force, point).astype(np.float32), s.r, s.quat, s.rdot,
                       s.theta, s.state.astype(np.int8), s.behavior.astype(np.int8), anim,
                       force, point))
        still = ((s.state == UPRIGHT) & (np.linalg.norm(s.rdot, axis=1) < k.rest_speed)
                 & (np.linalg.norm(s.omega, axis=1) < k.rest_rate) & (s.time >= push_end))
        rest_since = np.where(still, np.where(np.isnan(rest_since), s.time, rest_since), np.nan)
        over = (end < 0) & ((still & (s.time - rest_since >= watch.rest_hold))
                            | (s.time >= deadline))
        end[over] = len(frames) - 1
        rested[over] = rest_since[over]
    t, joints, r, quat, rdot, theta, state, behavior, anim, force, point = (
        np.stack(x) for x in zip(*frames, strict=True))
    names = tuple(viewer.joint_names)
    out = []
    for i, spec in enumerate(specs):
        f = slice(0, end[i] + 1)
        rest = None if np.isnan(rested[i]) else float(rested[i] - spec.push_time)
        out.append(TrialRecord(
            spec=spec,
            seen=Seen(watch.fps, joints[f, i].copy(), names, keyframes),
            hidden=Hidden(t[f], r[f, i], quat[f, i], rdot[f, i], theta[f, i], state[f, i],
                          behavior[f, i], anim[f, i], force[f, i], point[f, i]),
            rest_after=rest,
        ))
    return out


def run_trials(cfg: SimConfig, proto: Protocol, batches: Sequence[Sequence[TrialSpec]],
               workers: int = 1, cluster: str | None = None,
               on_batch: Callable[[int], None] | None = None,
               keyframes: str | None = None) -> list[TrialRecord]:
    """Every batch, locally in ``workers`` processes (1: this process) or on the Dask or
    Ray cluster at ``cluster``, seen through the keyframe set ``keyframes`` (default: the
    shipped one); records sorted by (seed, condition). ``on_batch(n)`` is called with each
    finished batch's trial count (for a progress bar)."""
    if workers < 1:
        raise UserError(f"--workers {workers}: must be at least 1")
    if cluster:
        results = _on_cluster(cluster, cfg, proto, batches, keyframes)
    elif workers == 1 or len(batches) == 1:
        results = (run_batch(cfg, proto, b, keyframes) for b in batches)
    else:
        results = _in_processes(workers, cfg, proto, batches, keyframes)
    records: list[TrialRecord] = []
    for batch in results:
        records += batch
        if on_batch is not None:
            on_batch(len(batch))
    return sorted(records, key=lambda rec: (rec.spec.seed, rec.spec.index))


def _in_processes(workers: int, cfg, proto, batches, keyframes
                  ) -> Iterator[list[TrialRecord]]:
    import multiprocessing

    # spawn: a forked child would inherit the parent's threads (a progress bar's) mid-lock
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(workers, len(batches)), mp_context=ctx) as pool:
        futures = [pool.submit(run_batch, cfg, proto, b, keyframes) for b in batches]
        for fut in as_completed(futures):
            yield fut.result()


def _on_cluster(address: str, cfg, proto, batches, keyframes
                ) -> Iterator[list[TrialRecord]]:
    """Dask distributed for tcp://, tls://, inproc:// or host:port addresses; Ray for
    ray://host:port (a Ray client) or ``ray`` (the cluster RAY_ADDRESS names or this
    machine runs, else a Ray instance started here)."""
    if address == "ray" or address.startswith("ray://"):
        try:
            import ray
        except ImportError:
            raise UserError(f"--cluster {address}: Ray is not installed "
                            "(pip install 'interact[ray]')") from None
        ray.init(address=None if address == "ray" else address, ignore_reinit_error=True,
                 include_dashboard=False, log_to_driver=False)
        remote = ray.remote(run_batch)
        pending = [remote.remote(cfg, proto, b, keyframes) for b in batches]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
        return
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError:
        raise UserError(f"--cluster {address}: Dask distributed is not installed "
                        "(pip install 'interact[cluster]')") from None
    try:
        client = Client(address, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as exc:
        raise UserError(f"--cluster {address}: cannot reach the scheduler: {exc}") from None
    with client:
        futures = [client.submit(run_batch, cfg, proto, b, keyframes, pure=False)
                   for b in batches]
        for fut in dask_completed(futures):
            yield fut.result()
