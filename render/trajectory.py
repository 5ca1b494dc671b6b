"""Rendering a recorded trajectory: PNG frames, an MP4, or a contact sheet of key frames.

The trajectory CSV (sim/trajectory.py, columns in SIM_API.md) is regrouped into (T, N, ...)
arrays; a frame at any time interpolates between the two samples around it (positions
linearly, orientations by normalised lerp), shows the contacts of the nearest sample (the
physics overlay, render.overlay) and the force of the sample at or before it,
so an arrow is drawn while the file says a force acts, and held ``ARROW_HOLD_S`` after it,
fading: a 0.1 s push lasts 3 frames of a 30 fps video, too short to see. The arrow's length
is the push's impulse (the whole push's: the file knows it).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common.errors import UserError
from render.camera import Camera
from render.overlay import PhysicsOverlay
from render.snapshot import PoseSource, SceneBuilder, Snapshot
from sim.clip import Clip
from sim.contacts import Contacts
from sim.state import CharacterState
from sim.trajectory import CONTACT_COLUMNS

VIDEO_SUFFIXES = (".mp4", ".mkv", ".mov", ".avi")
ARROW_HOLD_S = 0.5  # s a push's arrow stays after the push, fading out
FOLLOW_TAU_S = 0.2  # s, each of the follow camera's two low-pass poles
BODY_HEIGHT = 1.5  # m, for framing the camera around characters
COMPARE_GAP = 1.8  # m between characters compared side by side


@dataclass
class Trajectory:
    """Samples of N characters at T times: ``r`` (T,N,3), ``quat`` (T,N,4), ``rdot`` and
    ``theta`` (T,N,3), ``force`` and ``point`` (T,N,3), ``state``/``behavior`` (T,N) names;
    ``contacts`` (sim.contacts, each array (T,N,...)), None for files made before them."""

    t: np.ndarray
    ids: np.ndarray
    r: np.ndarray
    quat: np.ndarray
    rdot: np.ndarray
    theta: np.ndarray
    force: np.ndarray
    point: np.ndarray
    state: np.ndarray
    behavior: np.ndarray
    source: str = ""
    notes: tuple[str, ...] = ()  # HUD lines of every frame (what a comparison shows)
    contacts: Contacts | None = None

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @functools.cached_property
    def pushes(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Each character's pushes (runs of samples with a force): (T, N) index of the last
        push begun at or before each sample (-1: none yet), and per push its ``end`` time
        (when the force stopped), ``impulse`` (N·s, sample-and-hold), and the ``force`` and
        ``point`` of its strongest sample."""
        mag = np.linalg.norm(self.force, axis=-1)  # (T, N)
        on = mag > 0
        dt = np.diff(self.t, append=self.t[-1])
        last = np.full(on.shape, -1)
        rows: dict[str, list] = {"end": [], "impulse": [], "force": [], "point": []}
        for c in range(on.shape[1]):
            edges = np.diff(np.concatenate([[0], on[:, c].astype(int), [0]]))
            for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1),
                            strict=True):
                k = a + int(np.argmax(mag[a:b, c]))
                last[a:, c] = len(rows["end"])
                rows["end"].append(self.t[min(b, len(self.t) - 1)])
                rows["impulse"].append(float(np.sum(mag[a:b, c] * dt[a:b])))
                rows["force"].append(self.force[k, c])
                rows["point"].append(self.point[k, c])
        table = {k: np.array(v, float) for k, v in rows.items()}
        for k in ("force", "point"):
            table[k] = table[k].reshape(-1, 3)
        return last, table

    def arrows_at(self, t: float, i: int) -> tuple[np.ndarray, ...]:
        """The arrows at time ``t`` (sample ``i`` at or before it): each character's latest
        push while it acts, then fading over ``ARROW_HOLD_S``; see :class:`Snapshot`."""
        last, p = self.pushes
        n = last.shape[1]
        force, point = np.zeros((n, 3)), np.zeros((n, 3))
        impulse, alpha = np.zeros(n), np.zeros(n)
        for c in np.flatnonzero(last[i] >= 0):
            k = last[i, c]
            after = t - p["end"][k]
            if after < ARROW_HOLD_S:
                alpha[c] = 1.0 if after <= 0 else 1.0 - after / ARROW_HOLD_S
                force[c], point[c], impulse[c] = p["force"][k], p["point"][k], p["impulse"][k]
        return force, point, impulse, alpha

    @classmethod
    def from_columns(cls, cols: dict[str, np.ndarray], source: str = "") -> Trajectory:
        """From the column arrays of :func:`sim.trajectory.read_trajectory`."""
        t_all, ids_all = cols["t"], cols["id"]
        if len(t_all) == 0:
            raise UserError(f"{source}: the trajectory has no rows")
        ids = np.unique(ids_all)
        times, t_index = np.unique(t_all, return_inverse=True)
        n, tn = len(ids), len(times)
        if len(t_all) != n * tn:
            raise UserError(f"{source}: {len(t_all)} rows are not one per character ({n}) "
                            f"per time ({tn}); every sample time must list every id")
        slot = t_index * n + np.searchsorted(ids, ids_all)
        if len(np.unique(slot)) != len(slot):
            raise UserError(f"{source}: a character appears twice at the same time")

        def grid(names: list[str], default: float = 0.0) -> np.ndarray:
            out = np.full((tn * n, len(names)), default)
            for k, name in enumerate(names):
                if name in cols:
                    out[slot, k] = cols[name]
            return out.reshape(tn, n, len(names))

        def names(col: str, fallback: str) -> np.ndarray:
            out = np.full(tn * n, fallback, dtype=object)
            if col in cols:
                out[slot] = cols[col]
            return out.reshape(tn, n)

        quat = grid(["qw", "qx", "qy", "qz"])
        if not all(c in cols for c in ("qw", "qx", "qy", "qz")):
            raise UserError(f"{source}: the trajectory has no orientation columns qw,qx,qy,qz")
        quat /= np.maximum(np.linalg.norm(quat, axis=-1, keepdims=True), 1e-12)
        have = [c for c in CONTACT_COLUMNS if c in cols]
        if have and len(have) < len(CONTACT_COLUMNS):
            missing = [c for c in CONTACT_COLUMNS if c not in cols]
            raise UserError(f"{source}: the trajectory has some contact columns ({have[0]}) "
                            f"but not all (missing {', '.join(missing[:4])}"
                            f"{' ...' if len(missing) > 4 else ''})")
        contacts = Contacts.from_flat(grid(CONTACT_COLUMNS)) if have else None
        return cls(times, ids, grid(["x", "y", "z"]), quat, grid(["vx", "vy", "vz"]),
                   grid(["theta_x", "theta_y", "theta_z"]), grid(["fx", "fy", "fz"]),
                   grid(["px", "py", "pz"]), names("state", "upright"),
                   names("behavior", ""), source, contacts=contacts)

    @classmethod
    def from_states(cls, states: Sequence[CharacterState], force: np.ndarray | None = None,
                    point: np.ndarray | None = None, source: str = "",
                    contacts: Sequence[Contacts] | None = None) -> Trajectory:
        """From world snapshots taken in time order (``World.state()``), with the external
        force (T, N, 3) on each character at each and its point, and their contacts
        (``World.contacts()`` at each), as the CSV would hold."""
        from sim.state import BEHAVIOR_NAMES, STATE_NAMES

        if not states:
            raise UserError(f"{source}: no states to render")
        n = states[0].n
        zeros = np.zeros((len(states), n, 3))
        return cls(np.array([s.time for s in states]), np.arange(n),
                   np.stack([s.r for s in states]), np.stack([s.quat for s in states]),
                   np.stack([s.rdot for s in states]), np.stack([s.theta for s in states]),
                   zeros if force is None else np.asarray(force, float),
                   zeros if point is None else np.asarray(point, float),
                   np.array([[STATE_NAMES[k] for k in s.state] for s in states], dtype=object),
                   np.array([[BEHAVIOR_NAMES[k] for k in s.behavior] for s in states],
                            dtype=object), source,
                   contacts=None if contacts is None else Contacts.from_flat(
                       np.stack([c.flat() for c in contacts])))

    def snapshot(self, t: float) -> Snapshot:
        """The characters at time ``t`` (clamped to the file's span): positions and
        orientations interpolated, the contacts of the nearest sample, the rest (velocities,
        angles, states, force) of the sample at or before ``t``."""
        t = min(max(t, float(self.t[0])), float(self.t[-1]))
        i = int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 1))
        j = min(i + 1, len(self.t) - 1)
        span = self.t[j] - self.t[i]
        a = 0.0 if span <= 0 else (t - self.t[i]) / span
        r = (1 - a) * self.r[i] + a * self.r[j]
        qj = self.quat[j] * np.sign(np.sum(self.quat[i] * self.quat[j], axis=1,
                                           keepdims=True) + 1e-300)
        q = (1 - a) * self.quat[i] + a * qj
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        return Snapshot(t=t, r=r, quat=q, ids=self.ids, rdot=self.rdot[i], theta=self.theta[i],
                        state=list(self.state[i]),
                        behavior=list(self.behavior[i]), force=self.force[i],
                        point=self.point[i], arrows=self.arrows_at(t, i),
                        contacts=None if self.contacts is None else
                        self.contacts.take(j if a > 0.5 else i), status=list(self.notes))

    def frame_times(self, fps: float, speed: float = 1.0) -> np.ndarray:
        """Frame times at ``fps`` of output video (``speed`` < 1: slow motion); the first
        frame is the first sample, the last is within one frame of the end."""
        count = int(math.floor(self.duration / speed * fps + 1e-9)) + 1
        return self.t[0] + np.arange(count) * (speed / fps)


def side_by_side(traj: Trajectory, copies: int, camera: Camera, gap: float = COMPARE_GAP,
                 notes: Sequence[str] = ()) -> Trajectory:
    """``copies`` of every character doing exactly the same rigid-body motion, spread
    ``gap`` metres apart across the camera's view (copy k of character i is character
    k * N + i), for posing each copy with another keyframe set
    (:class:`render.snapshot.SplitPoser`)."""
    az = camera.azimuth
    right = np.array([math.cos(az), 0.0, -math.sin(az)])  # the screen's x in the world
    shifts = (np.arange(copies) - (copies - 1) / 2) * gap

    def stack(a: np.ndarray, moved: bool = False) -> np.ndarray:
        return np.concatenate([a + k * right if moved else a for k in shifts], axis=1)

    n = len(traj.ids)
    c = traj.contacts
    contacts = None if c is None else Contacts(
        np.concatenate([c.point + k * right for k in shifts], axis=1), stack(c.force),
        np.concatenate([c.cop + k * right[::2] for k in shifts], axis=1), stack(c.normal),
        np.concatenate([c.foot + k * right[::2] for k in shifts], axis=1))
    return Trajectory(traj.t, np.arange(copies * n), stack(traj.r, True), stack(traj.quat),
                      stack(traj.rdot), stack(traj.theta), stack(traj.force),
                      stack(traj.point, True), stack(traj.state), stack(traj.behavior),
                      traj.source, tuple(notes), contacts)


def aim_camera(camera: Camera, traj: Trajectory, times: np.ndarray) -> np.ndarray:
    """Camera targets (F, 3) for frames at ``times``. With ``follow``, one character is
    followed (its centre through a causal low-pass, two poles of ``FOLLOW_TAU_S``, so the
    view glides but never moves before the character does) and several are framed
    together, still; with ``auto_distance`` the distance is set so that the whole clip stays
    in view."""
    pts = traj.r.reshape(-1, 3)
    lo, hi = pts.min(0), pts.max(0)
    single = traj.r.shape[1] == 1 and camera.follow
    if camera.auto_distance:
        spread = 0.0 if single else float(np.linalg.norm((hi - lo)[[0, 2]])) / 2
        radius = max(spread + 0.6, BODY_HEIGHT / 2 + 0.4)
        camera.distance = 1.15 * radius / math.sin(camera.fov_y / 2)
    if not camera.follow:
        return np.tile(np.asarray(camera.target, float), (len(times), 1))
    if not single:
        center = (lo + hi) / 2
        center[1] = BODY_HEIGHT * 0.5
        return np.tile(center, (len(times), 1))
    dt = 1 / 120  # filter on a regular grid, then read it at the frame times
    grid = np.arange(traj.t[0], traj.t[-1] + dt, dt)
    com = np.array([traj.snapshot(t).r[0] for t in grid])
    gain = 1.0 - math.exp(-dt / FOLLOW_TAU_S)
    smooth = com.copy()
    for _ in range(2):  # each pass sees only the past: smooth[k] uses com[:k + 1]
        for k in range(1, len(smooth)):
            smooth[k] = smooth[k - 1] + gain * (smooth[k] - smooth[k - 1])
    out = np.stack([np.interp(times, grid, smooth[:, a]) for a in range(3)], axis=1)
    out[:, 1] = BODY_HEIGHT * 0.5
    return out


def iter_frames(traj: Trajectory, size: tuple[int, int], fps: float, camera: Camera,
                speed: float = 1.0, pose_fn: PoseSource | None = None, samples: int = 4,
                times: np.ndarray | None = None, overlay: PhysicsOverlay | None = None
                ) -> Iterator[tuple[float, Snapshot, np.ndarray]]:
    """Yield (time, snapshot, RGB image) for each frame, in time order, posed by
    :func:`posed`, with the physics ``overlay`` where it is on."""
    from render.offscreen import Offscreen

    times = traj.frame_times(fps, speed) if times is None else np.asarray(times, float)
    targets = aim_camera(camera, traj, times)
    builder = SceneBuilder(pose_fn=pose_fn, overlay=overlay)
    with Offscreen(size, samples=samples) as off:
        for snap, target in zip(posed(traj, times, pose_fn), targets, strict=True):
            camera.target = target
            yield snap.t, snap, off.render(builder.build(snap), camera)


def posed(traj: Trajectory, times: np.ndarray, pose_fn: PoseSource | None
          ) -> Iterator[Snapshot]:
    """The snapshot at each of ``times`` (in order) with its displayed pose (``pose``; None
    without a pose source: the rest pose). A stateful pose source
    (:class:`render.snapshot.KeyframePoser`) is also shown every sample between them, so it
    integrates the motion at the file's rate however sparse the times are. The renderer, the
    exporters and ``interact pose --positions`` all pose through here: they see the same."""
    last = -np.inf
    for t in np.asarray(times, float):
        if pose_fn is not None:
            for ts in traj.t[(traj.t > last) & (traj.t < t)]:
                pose_fn(traj.snapshot(float(ts)))
        last = t
        snap = traj.snapshot(float(t))
        if pose_fn is not None:
            snap.pose = pose_fn(snap)
        yield snap


def render_trajectory(traj: Trajectory, out: str | Path, size: tuple[int, int] = (1280, 720),
                      fps: float = 60.0, camera: Camera | None = None, speed: float = 1.0,
                      pose_fn: PoseSource | None = None,
                      samples: int = 4, progress: Callable[[int, int], None] | None = None,
                      overlay: PhysicsOverlay | None = None) -> int:
    """Write the trajectory as a video (``out`` ending .mp4/.mkv/.mov/.avi) or as numbered
    PNGs in the folder ``out``. Returns the number of frames written."""
    from render.offscreen import VideoWriter, save_png

    out = Path(out)
    camera = camera or Camera()
    times = traj.frame_times(fps, speed)
    is_video = out.suffix.lower() in VIDEO_SUFFIXES
    if is_video:
        writer = VideoWriter(out, size, fps)
    else:
        if out.exists() and not out.is_dir():
            raise UserError(f"{out}: exists and is not a folder (give DIR/ or VIDEO.mp4)")
        if out.suffix and not out.is_dir():  # x.txt: a typo, not a folder to make
            raise UserError(f"{out}: not a video ({' '.join(VIDEO_SUFFIXES)}); for PNG frames "
                            "give a folder (DIR/)")
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"{out}: cannot create the folder: {exc.strerror}") from None
    n = 0
    try:
        for _t, _snap, image in iter_frames(traj, size, fps, camera, speed, pose_fn,
                                            samples=samples, times=times, overlay=overlay):
            if is_video:
                writer.write(image)
            else:
                try:
                    save_png(out / f"frame_{n:05d}.png", image)
                except OSError as exc:
                    raise UserError(f"{out}: cannot write frame {n}: {exc.strerror}") from None
            n += 1
            if progress is not None:
                progress(n, len(times))
    except BaseException:
        if is_video:
            writer.abort()
        raise
    if is_video:
        writer.close()
    return n


def key_times(traj: Trajectory, count: int = 6) -> np.ndarray:
    """Moments worth a still: the start, the middle of each push, each change of controller
    state, the end; thinned or padded with evenly spaced times to ``count``."""
    t = traj.t
    events = [t[0], t[-1]]
    acting = np.concatenate([[False], np.linalg.norm(traj.force, axis=-1).max(axis=1) > 0,
                             [False]])
    onsets = np.flatnonzero(acting[1:] & ~acting[:-1])
    ends = np.flatnonzero(~acting[1:] & acting[:-1]) - 1
    events += list((t[onsets] + t[ends]) / 2)  # mid-push: the arrow is on screen
    changed = np.flatnonzero((traj.state[1:] != traj.state[:-1]).any(axis=1)) + 1
    events += list(t[changed])
    ev = np.unique(np.clip(events, t[0], t[-1]))
    if len(ev) > count:
        keep = np.unique(np.round(np.linspace(0, len(ev) - 1, count)).astype(int))
        ev = ev[keep]
    while len(ev) < count:
        gaps = np.diff(ev)
        k = int(np.argmax(gaps))
        ev = np.insert(ev, k + 1, ev[k] + gaps[k] / 2)
    return ev


def contact_sheet(traj: Trajectory, out: str | Path, times: np.ndarray | None = None,
                  tile: tuple[int, int] = (480, 360), cols: int = 3,
                  camera: Camera | None = None,
                  pose_fn: PoseSource | None = None,
                  overlay: PhysicsOverlay | None = None) -> Path:
    """One PNG with a grid of stills at ``times`` (default :func:`key_times`), each with its
    HUD (time, states, force)."""
    from PIL import Image

    times = key_times(traj) if times is None else np.asarray(times, float)
    rows = math.ceil(len(times) / cols)
    sheet = Image.new("RGB", (cols * tile[0], rows * tile[1]), (20, 22, 26))
    frames = iter_frames(traj, tile, 30.0, camera or Camera(), pose_fn=pose_fn, times=times,
                         overlay=overlay)
    for k, (_t, _snap, image) in enumerate(frames):
        sheet.paste(Image.fromarray(image), ((k % cols) * tile[0], (k // cols) * tile[1]))
    out = Path(out)
    sheet.save(out)
    return out


def reaction_times(traj: Trajectory, count: int = 8) -> np.ndarray:
    """Panel times for a reaction sheet: just before the first push, during it, its first
    moments, then evenly to a half second after the last change of controller state (the
    recovery), never past the end."""
    t = traj.t
    acting = np.linalg.norm(traj.force, axis=-1).max(axis=1) > 0
    t0 = float(t[np.argmax(acting)]) if acting.any() else float(t[0])
    changed = np.flatnonzero((traj.state[1:] != traj.state[:-1]).any(axis=1)) + 1
    t_end = min(float(t[changed[-1]]) + 0.5 if len(changed) else t0 + 2.0, float(t[-1]))
    early = [t0 - 0.1, t0 + 0.05, t0 + 0.3, t0 + 0.7]
    late = np.linspace(t0 + 1.2, max(t_end, t0 + 1.3), max(count - len(early), 1))
    return np.clip(np.concatenate([early, late]), t[0], t[-1])


def reaction_sheet(traj: Trajectory, out: str | Path, labels: Sequence[str],
                   times: np.ndarray | None = None, tile: tuple[int, int] = (200, 280),
                   pose_fn: Callable[[Snapshot], np.ndarray | None] | None = None,
                   azimuth_deg: float = 55.0, overlay: PhysicsOverlay | None = None) -> Path:
    """One PNG, one row per character labelled ``labels[i]``, a panel per time (default
    :func:`reaction_times`), each cropped to that character (a camera on it, the others left
    out) with the time and its controller state under it."""
    from PIL import Image, ImageDraw

    from render.offscreen import Offscreen

    times = reaction_times(traj) if times is None else np.asarray(times, float)
    n = len(traj.ids)
    label_h, caption_h = 22, 16
    sheet = Image.new("RGB", (len(times) * tile[0], n * (tile[1] + label_h + caption_h)),
                      (20, 22, 26))
    draw = ImageDraw.Draw(sheet)
    builder = SceneBuilder(pose_fn=pose_fn, overlay=overlay)
    cam = Camera(azimuth=math.radians(azimuth_deg), elevation=math.radians(12.0),
                 distance=3.2, follow=False, auto_distance=False)
    with Offscreen(tile, samples=4) as off:
        for k, snap in enumerate(posed(traj, times, pose_fn)):
            for c in range(n):
                one = snap.take(slice(c, c + 1))
                one.status = []
                cam.target = np.array([one.r[0, 0], 0.8, one.r[0, 2]])
                image = off.render(builder.build(one, hud=[]), cam)
                y = c * (tile[1] + label_h + caption_h)
                sheet.paste(Image.fromarray(image), (k * tile[0], y + label_h))
                draw.text((k * tile[0] + 4, y + label_h + tile[1] + 2),
                          f"{snap.t:.2f} s  {one.state[0]}", fill=(200, 200, 200))
                if k == 0:
                    draw.text((4, y + 5), labels[c], fill=(235, 235, 235))
    out = Path(out)
    sheet.save(out)
    return out


def displayed_clips(traj: Trajectory, fps: float, keyframes: str | None = None,
                    ids: Sequence[int] | None = None,
                    progress: Callable[[int, int], None] | None = None) -> list[Clip]:
    """The characters as they are displayed, one :class:`sim.clip.Clip` each (``ids``:
    which; default all), sampled at ``fps`` over the trajectory: S_r as displayed (the rigid
    body's frame moved by the ground offset) and every joint after the display layers
    (:class:`sim.display.Display`), what the renderer draws. The one place exports take their
    poses from. ``progress(done, total)`` after each frame posed."""
    from render.snapshot import KeyframePoser

    poser = KeyframePoser(keyframes)
    skel = poser.skeleton
    known = [int(i) for i in traj.ids]
    for i in ids or []:
        if i not in known:
            raise UserError(f"{traj.source}: no character {i} (it has "
                            f"{', '.join(map(str, known))})")
    chars = list(range(len(known))) if ids is None else [known.index(i) for i in ids]
    times = traj.frame_times(fps)
    poses = []
    for snap in posed(traj, times, poser):
        poses.append(snap.pose)
        if progress is not None:
            progress(len(poses), len(times))
    rest = np.broadcast_to(skel.offsets[0], (len(times), 3))
    return [Clip(f"character_{traj.ids[c]}", times - times[0],
                 np.stack([p.root_p[c] for p in poses]), np.stack([p.root_q[c] for p in poses]),
                 rest.copy(), np.stack([p.local[c] for p in poses])) for c in chars]
