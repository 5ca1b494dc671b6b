"""A simulated push, rendered: the body moves and tilts as the trajectory says, the force
arrow shows exactly while the force acts, and videos / frames / the CLI come out right."""

from __future__ import annotations

import math

import numpy as np
import pytest

from common import rotations as rot
from interact.cli import main
from interact.trajectories import load_trajectory
from render.camera import Camera
from render.offscreen import probe_video
from render.snapshot import (
    ARROW_M_PER_NS,
    ARROW_MAX_LENGTH,
    ARROW_MIN_LENGTH,
    IMPACT_RADIUS,
    KeyframePoser,
    SceneBuilder,
)
from render.trajectory import ARROW_HOLD_S, contact_sheet, key_times, render_trajectory

from .test_headless import H, W, silhouette


@pytest.fixture(scope="module")
def push_csv(tmp_path_factory):
    """2.2 s of one character taking the paper's strong push to the chest at t = 0.3 s."""
    path = tmp_path_factory.mktemp("traj") / "push.csv"
    assert main(["simulate", "--characters", "1", "--duration", "2.2",
                 "--impact", "at=0.3,force=strong,h=1.0,pos=0,dir=0", "--out", str(path)]) == 0
    return path


def principal_angle(mask: np.ndarray) -> float:
    """Direction of the mask's long axis in the image (radians, 0 = right, -pi/2 = up)."""
    ys, xs = np.nonzero(mask)
    pts = np.stack([xs - xs.mean(), ys - ys.mean()])
    w, v = np.linalg.eigh(pts @ pts.T)
    axis = v[:, np.argmax(w)]
    return math.atan2(axis[1], axis[0])


def line_angle(a: np.ndarray, b: np.ndarray) -> float:
    d = b - a
    return math.atan2(d[1], d[0])


def axis_gap(a: float, b: float) -> float:
    """Angle between two undirected lines."""
    d = (a - b) % math.pi
    return min(d, math.pi - d)


def test_push_moves_and_tilts_the_silhouette_as_the_trajectory_says(off, push_csv):
    traj = load_trajectory(push_csv)
    builder = SceneBuilder()  # rest pose: the body's silhouette is the rigid body's
    cam = Camera(target=np.array([0.0, 0.7, -0.4]), distance=4.5, azimuth=math.radians(90),
                 elevation=math.radians(5), follow=False)
    tilt = np.degrees(np.abs(traj.theta[:, 0, 2]))
    t_tilted = float(traj.t[np.argmax(tilt > 30)])  # mid-fall, 30 degrees back
    assert traj.state[np.searchsorted(traj.t, t_tilted), 0] == "falling"
    frames = {}
    for t in (0.2, t_tilted):
        snap = traj.snapshot(t)
        _, mask = silhouette(off, builder.build(snap, hud=[]), cam)
        ys, xs = np.nonzero(mask)
        up = rot.rotate(snap.quat[0], np.array([0.0, 1.0, 0.0]))
        body = cam.project(np.stack([snap.r[0] - 0.8 * up, snap.r[0] + 0.7 * up]), W, H)
        frames[t] = (np.array([xs.mean(), ys.mean()]), principal_angle(mask), body,
                     cam.project(snap.r[0], W, H))
    (c0, a0, body0, com0), (c1, a1, body1, com1) = frames[0.2], frames[t_tilted]
    # it moves the way its centre of mass moves on screen...
    moved, expected = c1 - c0, com1 - com0
    assert np.linalg.norm(moved) > 5
    assert np.dot(moved, expected) / (np.linalg.norm(moved) * np.linalg.norm(expected)) > 0.9
    # ...and leans the way its body axis leans: upright first, then tilted as the file says
    assert axis_gap(a0, line_angle(*body0)) < math.radians(5)
    assert axis_gap(a1, line_angle(*body1)) < math.radians(8)
    assert axis_gap(a1, a0) > math.radians(20)


def test_force_arrow_shows_while_the_force_acts_then_fades_out(off, push_csv):
    traj = load_trajectory(push_csv)
    acting = np.linalg.norm(traj.force[:, 0], axis=1) > 0
    on = traj.t[acting]
    assert len(on) > 2
    builder = SceneBuilder()
    cam = Camera(target=np.array([0.0, 0.8, 0.0]), distance=3.5, azimuth=math.radians(60),
                 follow=False)
    end = traj.pushes[1]["end"][0]
    alphas = []
    for t, expect in ((on[0] - 0.05, False), (on[len(on) // 2], True), (end + 0.1, True),
                      (end + 0.4, True), (end + ARROW_HOLD_S + 0.05, False)):
        snap = traj.snapshot(float(t))
        scene = builder.build(snap, hud=[])
        assert (len(scene.arrows) > 0) == expect, t
        assert (len(scene.on_top) > 0) == expect  # the impact point, never hidden
        if expect:
            alphas.append(float(scene.arrows[0, 20]))
        if expect and len(alphas) == 1:
            with_arrow = off.render(scene, cam).astype(int)
            scene.arrows = scene.arrows[:0]
            without = off.render(scene, cam).astype(int)
            changed = np.abs(with_arrow - without).sum(axis=2) > 30
            ys, xs = np.nonzero(changed)
            assert len(xs) > 30
            # the arrow ends at the application point the file gives, along the force, as
            # long as the push's impulse says (600 N for 0.1 s: 60 N s -> 0.6 m)
            impulse = traj.pushes[1]["impulse"][0]
            assert impulse == pytest.approx(np.sum(np.linalg.norm(traj.force[acting, 0], axis=1)
                                                   * np.diff(traj.t)[acting[:-1]]), rel=0.01)
            length = np.clip(impulse * ARROW_M_PER_NS, ARROW_MIN_LENGTH, ARROW_MAX_LENGTH)
            unit = snap.force[0] / np.linalg.norm(snap.force[0])
            # (the impact marker covers the last IMPACT_RADIUS of it, in both renders)
            tip = cam.project(snap.point[0] - unit * 1.5 * IMPACT_RADIUS, W, H)
            tail = cam.project(snap.point[0] - unit * length, W, H)
            d = np.hypot(xs - tip[0], ys - tip[1])
            assert d.min() < 4
            assert np.hypot(xs - tail[0], ys - tail[1]).min() < 4
    assert alphas[0] == 1.0 > alphas[1] > alphas[2] > 0  # held after the push, fading


def test_keyframe_pose_changes_the_falling_body(off, push_csv):
    traj = load_trajectory(push_csv)
    poser = KeyframePoser()
    t_fall = float(traj.t[np.argmax(traj.state[:, 0] == "falling")]) + 0.3
    pose = None
    for t in traj.t[traj.t <= t_fall]:
        pose = poser(traj.snapshot(float(t)))
    q = pose.local
    assert q.shape == (1, poser.skeleton.n_joints, 4)
    assert np.abs(q[..., 0]).min() < 0.99  # some joint bent away from the rest pose
    cam = Camera(target=np.array([0.0, 0.6, -0.5]), distance=4.0, follow=False)
    snap = traj.snapshot(t_fall)
    _, rest = silhouette(off, SceneBuilder().build(snap, hud=[]), cam)
    snap.pose = pose
    _, posed = silhouette(off, SceneBuilder().build(snap, hud=[]), cam)
    assert (rest ^ posed).sum() > 0.15 * rest.sum()


def test_mp4_has_the_frame_count_and_size(tmp_path, push_csv):
    traj = load_trajectory(push_csv)
    out = tmp_path / "push.mp4"
    n = render_trajectory(traj, out, size=(160, 96), fps=15.0)
    assert n == math.floor(traj.duration * 15.0 + 1e-9) + 1
    info = probe_video(out)
    assert info["frames"] == n and info["size"] == (160, 96) and info["fps"] == 15.0
    half = render_trajectory(traj, tmp_path / "slow.mp4", size=(160, 96), fps=15.0, speed=0.5)
    assert half == math.floor(traj.duration * 30.0 + 1e-9) + 1


def test_png_frames_and_contact_sheet(tmp_path, push_csv):
    from PIL import Image

    traj = load_trajectory(push_csv)
    n = render_trajectory(traj, tmp_path / "frames", size=(96, 64), fps=5.0)
    files = sorted((tmp_path / "frames").glob("frame_*.png"))
    assert len(files) == n == math.floor(traj.duration * 5 + 1e-9) + 1
    assert Image.open(files[0]).size == (96, 64)
    times = key_times(traj, 6)
    acting = traj.t[np.linalg.norm(traj.force[:, 0], axis=1) > 0]
    assert len(times) == 6 and times[0] == traj.t[0] and times[-1] == traj.t[-1]
    assert any(acting[0] <= t <= acting[-1] for t in times)  # a still mid-push
    sheet = contact_sheet(traj, tmp_path / "sheet.png", tile=(96, 64), cols=3)
    assert Image.open(sheet).size == (288, 128)


def test_render_cli(tmp_path, push_csv, capsys):
    out = tmp_path / "cli.mp4"
    assert main(["render", str(push_csv), "--out", str(out), "--size", "128x96", "--fps", "10",
                 "--camera", "azimuth=90,elevation=20", "--sheet",
                 str(tmp_path / "s.png")]) == 0
    assert "wrote 23 frames" in capsys.readouterr().out
    assert probe_video(out)["frames"] == 23 and (tmp_path / "s.png").is_file()
    assert main(["render", str(push_csv), "--out", str(tmp_path / "x.mp4"),
                 "--size", "127x96"]) == 2
    assert "even" in capsys.readouterr().err
    assert main(["render", str(push_csv), "--camera", "zoom=2"]) == 2
    assert "unknown key 'zoom'" in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text("t,id,x\n0,0,0\n")
    assert main(["render", str(bad)]) == 2
    assert "not a trajectory CSV" in capsys.readouterr().err


def test_trajectory_from_world_states_matches_the_csv(tmp_path):
    import io

    from render.trajectory import Trajectory
    from sim import scenario
    from sim.config import load_sim_config
    from sim.impacts import parse_impact
    from sim.trajectory import TrajectoryWriter, read_trajectory
    from sim.world import World

    cfg = load_sim_config()
    world = World(cfg, 2)
    world.schedule_impact(parse_impact("at=0.05,force=strong,h=1.0,pos=0,dir=0,id=1", cfg, 2))
    states, forces, points, contacts = [], [], [], []
    text = io.StringIO()
    writer = TrajectoryWriter(text)

    def keep(w, s):
        states.append(s)
        forces.append(w.applied_force.copy())
        points.append(w.applied_point.copy())
        contacts.append(w.contacts())
        writer.write(s, w.applied_force, w.applied_point, contacts[-1])

    scenario.run(world, 0.3, 10, keep)
    mem = Trajectory.from_states(states, np.stack(forces), np.stack(points),
                                 contacts=contacts)
    csv = tmp_path / "t.csv"
    csv.write_text(text.getvalue())
    disk = Trajectory.from_columns(read_trajectory(csv), str(csv))
    assert np.allclose(mem.t, disk.t) and (mem.state == disk.state).all()
    for name in ("r", "quat", "rdot", "theta", "force", "point"):
        assert np.allclose(getattr(mem, name), getattr(disk, name), rtol=1e-5, atol=1e-5), name
    assert np.linalg.norm(mem.force[:, 1], axis=1).max() > 0 and not mem.force[:, 0].any()
    for name in ("point", "force", "cop", "normal", "foot"):  # the physics overlay's
        a, b = getattr(mem.contacts, name), getattr(disk.contacts, name)
        assert a.shape == b.shape and np.allclose(a, b, rtol=1e-5, atol=1e-4), name
    assert mem.contacts.normal.max() > 300  # it stands on the floor


def test_a_push_from_behind_shows_in_a_colour_no_character_wears(off):
    from render.character import COLORS, SHIRTS
    from render.snapshot import ARROW_COLOR, Snapshot

    worn = np.vstack([SHIRTS, np.array(list(COLORS.values()))])
    assert np.linalg.norm(worn - ARROW_COLOR, axis=1).min() > 0.4
    cam = Camera(target=np.array([0.0, 1.0, 0.0]), distance=3.0, azimuth=0.0, follow=False)
    behind = np.array([[0.0, 1.1, -0.12]])  # on the character's back, seen from the front
    snap = Snapshot(t=0.0, r=np.array([[0.0, 0.75, 0.0]]), quat=np.array([[1.0, 0, 0, 0]]),
                    force=np.array([[0.0, 0.0, 600.0]]), point=behind)
    image = off.render(SceneBuilder().build(snap, hud=[]), cam).astype(float) / 255
    lime = np.linalg.norm(image[..., :3] - np.array(ARROW_COLOR), axis=-1) < 0.35
    tip = cam.project(behind[0], W, H)
    ys, xs = np.nonzero(lime)
    assert len(xs) > 20 and np.hypot(xs - tip[0], ys - tip[1]).min() < 6  # over the body


def test_the_follow_camera_never_moves_before_the_character_does():
    from render.trajectory import Trajectory, aim_camera

    t = np.arange(0.0, 3.0, 0.01)
    n = len(t)
    r = np.zeros((n, 1, 3))
    r[:, 0, 1] = 0.75
    r[t >= 1.0, 0, 0] = 2.0 * (t[t >= 1.0] - 1.0)  # still, then walks off along x at 2 m/s
    z3 = np.zeros((n, 1, 3))
    traj = Trajectory(t, np.array([0]), r, np.tile([1.0, 0, 0, 0], (n, 1, 1)), z3, z3, z3, z3,
                      np.full((n, 1), "upright", object), np.full((n, 1), "", object))
    times = np.arange(0.0, 2.9, 1 / 30)
    target = aim_camera(Camera(), traj, times)
    assert np.all(target[times < 1.0, 0] == 0.0)  # no look-ahead
    later = times > 1.2
    assert np.all(np.diff(target[later, 0]) > 0)  # then it follows, behind the character
    assert np.all(target[later, 0] < r[np.searchsorted(t, times[later]), 0, 0])


def test_the_floor_checker_does_not_alias_near_the_horizon():
    from render.offscreen import Offscreen
    from render.snapshot import Snapshot

    snap = Snapshot(t=0.0, r=np.array([[0.0, 0.75, 0.0]]), quat=np.array([[1.0, 0, 0, 0]]))
    cam = Camera(target=np.array([0.0, 0.8, 0.0]), distance=4.0, azimuth=math.radians(30),
                 elevation=math.radians(6), follow=False)
    with Offscreen((640, 360), samples=0) as o:  # no MSAA: the shader's filter alone
        gray = o.render(SceneBuilder().build(snap, hud=[]), cam)[..., :3].mean(axis=2)
    # the band just below the horizon, left of the character: cells far smaller than a
    # pixel, which unfiltered turn to noise (mean step 1.4 grey levels here) and filtered
    # fade to their mean
    band = gray[130:150, :250]
    assert np.abs(np.diff(band, axis=1)).mean() < 0.3


def test_the_reaction_sheet_starts_before_the_push_and_rows_are_characters(push_csv, tmp_path):
    from PIL import Image

    from render.trajectory import reaction_sheet, reaction_times

    traj = load_trajectory(push_csv)
    onset = traj.t[np.argmax(np.linalg.norm(traj.force[:, 0], axis=1) > 0)]
    times = reaction_times(traj)
    assert times[0] < onset < times[1]  # just before, then during the push
    assert np.all(np.diff(times) > 0) and times[-1] <= traj.t[-1]
    out = reaction_sheet(traj, tmp_path / "sheet.png", ["#0 strong push"], times=times[:3],
                         tile=(120, 160))
    image = np.asarray(Image.open(out).convert("RGB")).astype(int)
    assert image.shape[1] == 3 * 120  # a panel per time, a row per character
    # cropped to the character: its silhouette fills a good part of each panel
    panel = image[22:22 + 160, :120]
    edges = np.abs(np.diff(panel, axis=1)).sum(axis=2) > 60
    assert edges.sum() > 100


def test_live_snapshots_get_their_push_held_and_faded():
    from render.snapshot import Snapshot

    builder = SceneBuilder()
    r, q = np.array([[0.0, 0.75, 0.0]]), np.array([[1.0, 0, 0, 0]])
    push, none = np.array([[0.0, 0.0, -300.0]]), np.zeros((1, 3))
    point = np.array([[0.0, 1.1, 0.1]])

    def alpha(t, force):
        scene = builder.build(Snapshot(t=t, r=r, quat=q, force=force, point=point), hud=[])
        return float(scene.arrows[0, 20]) if len(scene.arrows) else 0.0

    assert alpha(0.00, none) == 0.0
    assert alpha(0.05, push) == alpha(0.10, push) == 1.0  # while it acts
    assert alpha(0.20, none) == 1.0  # the first snapshot without it: the push ended now
    faded = [alpha(t, none) for t in (0.3, 0.45, 0.6, 0.75)]
    assert 1.0 > faded[0] > faded[1] > faded[2] > 0.0 == faded[3]
    assert alpha(0.05, push) == 1.0  # time went back (a new session): starts afresh
