"""The physics overlay (render.overlay): the body MuJoCo simulates at the rigid body's pose, the
contacts with their normal forces and the centre of pressure, over the pose; the window's O
key; ``interact render --overlay``; files made before contacts were kept (the body only)."""

from __future__ import annotations

import csv
import io
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import glfw
import numpy as np
import pytest

from common.errors import UserError
from render.camera import Camera
from render.overlay import (
    CONTACT_COLOR,
    CONTACT_RADIUS,
    COP_COLOR,
    COP_RADIUS,
    COP_THICKNESS,
    LEGEND,
    REGION_RADIUS,
    PhysicsOverlay,
    cop_region,
)
from render.scene import INSTANCE_FLOATS
from render.snapshot import SceneBuilder, Snapshot
from render.trajectory import Trajectory, iter_frames
from sim import scenario
from sim.config import load_sim_config
from sim.controller import _ellipse_norm
from sim.impacts import parse_impact
from sim.state import STATE_NAMES, heading_vector
from sim.trajectory import COLUMNS, CONTACT_COLUMNS, TrajectoryWriter, read_trajectory
from sim.world import World

REPO = Path(__file__).resolve().parents[2]
OLD_RECORDING = Path(__file__).parent / "data" / "recorded_before_overlay.mcap"
# character 0: a weak push (steps back and stands), character 1: a strong one (falls, lies)
PUSHES = ("at=0.3,force=weak,h=1.0,pos=0,dir=0,id=0", "at=0.3,force=strong,h=1.0,pos=0,dir=0,id=1")


def _rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(rotations (K,3,3), positions, scales, params) of capsule-mesh rows."""
    rot = rows[:, 0:9].reshape(-1, 3, 3).transpose(0, 2, 1)  # rows hold the columns
    return rot, rows[:, 9:12], rows[:, 12:15], rows[:, 15:17]


def _of_color(rows: np.ndarray, color: tuple) -> np.ndarray:
    return rows[np.all(np.abs(rows[:, 17:20] - np.asarray(color[:3])) < 1e-6, axis=1)]


@pytest.fixture(scope="module")
def run():
    """A world of the two pushes sampled every 20 ms for 2.5 s, its model and a trajectory
    of it with the contacts (what ``interact simulate`` writes)."""
    cfg = load_sim_config()
    cfg = replace(cfg, world=replace(cfg.world, spacing=5.0, character_contacts=False))
    world = World(cfg, 2)
    for spec in PUSHES:
        world.schedule_impact(parse_impact(spec, cfg, 2))
    states, geoms, contacts, forces, points = [], [], [], [], []
    text = io.StringIO()
    writer = TrajectoryWriter(text)

    def keep(w, s):
        states.append(s)
        geoms.append((w.data.geom_xpos.copy(), w.data.geom_xmat.copy()))
        contacts.append(w.contacts())
        forces.append(w.applied_force.copy())
        points.append(w.applied_point.copy())
        writer.write(s, w.applied_force, w.applied_point, contacts[-1])

    scenario.run(world, 2.5, 20, keep)
    traj = Trajectory.from_states(states, np.stack(forces), np.stack(points),
                                  contacts=contacts)
    return world, states, geoms, contacts, traj, text.getvalue()


def _snap(states, contacts, k: int) -> Snapshot:
    s = states[k]
    return Snapshot(t=s.time, r=s.r, quat=s.quat, state=[STATE_NAMES[i] for i in s.state],
                    contacts=contacts[k])


def test_the_overlay_adds_exactly_the_bodys_shapes_at_its_pose(run):
    """Its primitives are the model's geoms: the trunk ellipsoid and the feet capsule of each
    character, with MuJoCo's sizes, where MuJoCo has them, also mid-fall and turned."""
    world, states, geoms, contacts, _, _ = run
    m = world.model
    trunk, feet = world.layout.char_geoms[:, 0], world.layout.char_geoms[:, 1]
    overlay = PhysicsOverlay.of_config(world.cfg)
    for k in (3, 40, 60):  # standing, and character 1 falling
        snap = _snap(states, contacts, k)
        off = SceneBuilder(overlay=overlay).build(snap, hud=[])
        overlay.on = True
        on = SceneBuilder(overlay=overlay).build(snap, hud=[])
        overlay.on = False
        assert len(off.overlay) == 0 and np.array_equal(on.capsules, off.capsules)
        assert on.overlay.shape == (4, INSTANCE_FLOATS)  # 2 characters x (trunk, feet)
        rot, pos, scale, params = _rows(on.overlay)
        xpos, xmat = geoms[k]
        for i in range(2):  # ellipsoids first, then the capsules
            t, f = trunk[i], feet[i]
            assert np.allclose(pos[i], xpos[t], atol=1e-5)
            assert np.allclose(rot[i], xmat[t].reshape(3, 3), atol=1e-5)
            assert np.allclose(scale[i], m.geom_size[t], atol=1e-6)
            assert np.allclose(params[i], [1.0, 0.0])
            assert np.allclose(pos[2 + i], xpos[f], atol=1e-5)
            assert np.allclose(params[2 + i], m.geom_size[f][:2], atol=1e-6)  # radius, half
            along = rot[2 + i][:, 1]  # the capsule mesh runs along its local y, MuJoCo's z
            assert abs(along @ xmat[f].reshape(3, 3)[:, 2]) == pytest.approx(1.0, abs=1e-5)
    tilt = np.degrees(np.arccos(states[60].rot[1, 1, 1]))
    assert tilt > 20  # the check above saw character 1 leaning


def test_the_cop_marker_lies_on_the_floor_within_the_feet_region(run):
    world, states, _, contacts, _, _ = run
    k = world.cfg.controller
    axes = (k.cop_front, k.cop_back, k.cop_side)
    overlay = PhysicsOverlay.of_config(world.cfg, on=True)
    builder = SceneBuilder(overlay=overlay)
    moved, drawn = 0.0, 0
    for j, s in enumerate(states):
        assert s.state[0] == 0  # character 0 (the weak push) stays upright throughout
        scene = builder.build(_snap(states, contacts, j).take(slice(0, 1)), hud=[])
        _, pos, scale, params = _rows(_of_color(scene.on_top, COP_COLOR))
        is_disc = np.isclose(scale[:, 0], COP_RADIUS)
        # the one CoP marker, a flat disc lying on the floor; none in the air (t = 0: the
        # feet just touch it, no force yet)
        assert is_disc.sum() == int(contacts[j].normal[0] > 0)
        if not is_disc.any():
            continue
        drawn += 1
        disc = pos[is_disc]
        assert disc[0, 1] == pytest.approx(COP_THICKNESS) and \
            scale[is_disc][0, 1] == pytest.approx(COP_THICKNESS)
        heading = heading_vector(s.quat[:1])
        foot = contacts[j].foot[:1]
        assert _ellipse_norm((disc[:, ::2] - foot)[None], heading, np.array([axes]))[0][0] \
            <= 1.0 + 1e-5
        # the outline drawn is that ellipse: every corner on its edge
        edge = cop_region(foot, heading, axes)
        assert np.allclose(_ellipse_norm((edge[0, :, ::2] - foot)[None], heading,
                                         np.array([axes]))[0], 1.0)
        assert np.isclose(params[:, 0], REGION_RADIUS).sum() == len(edge[0])
        moved = max(moved, float(np.linalg.norm(disc[0, ::2] - states[0].r[0, ::2])))
    assert drawn >= len(states) - 1 and moved > 0.1  # the CoP went with the steps


def test_contact_markers_at_the_feet_standing_and_at_the_trunk_lying(run):
    world, states, geoms, contacts, _, _ = run
    overlay = PhysicsOverlay.of_config(world.cfg, on=True)
    builder = SceneBuilder(overlay=overlay)
    feet_geom = world.layout.char_geoms[:, 1]
    trunk_geom = world.layout.char_geoms[1, 0]
    radius, half = world.model.geom_size[feet_geom[0], :2]
    # standing still (t = 0.08 s): two contacts per character, at the ends of its feet
    scene = builder.build(_snap(states, contacts, 4), hud=[])
    _, pos, scale, params = _rows(_of_color(scene.on_top, CONTACT_COLOR))
    assert len(pos) == 4 and np.allclose(params[:, 0], CONTACT_RADIUS)
    xpos, xmat = geoms[4]
    for i in range(2):
        axis = xmat[feet_geom[i]].reshape(3, 3)[:, 2]
        ends = xpos[feet_geom[i]] + np.outer([-half, half], axis) - [0.0, radius, 0.0]
        near = np.linalg.norm(pos[:, None] - ends[None], axis=2).min(axis=0)
        assert near.max() < 5e-3
    arrows = _of_color(scene.arrows, CONTACT_COLOR)
    rot, _, _, _ = _rows(arrows)
    assert len(arrows) == 4 and np.allclose(rot[:, :, 1], [0.0, 1.0, 0.0], atol=1e-6)  # up
    # lying (character 1, 2.5 s): a contact where its trunk touches the floor
    last = len(states) - 1
    assert STATE_NAMES[states[last].state[1]] in ("fallen", "standing_up")
    scene = builder.build(_snap(states, contacts, last).take(slice(1, 2)), hud=[])
    _, pos, _, _ = _rows(_of_color(scene.on_top, CONTACT_COLOR))
    xpos, xmat = geoms[last]
    semi = world.model.geom_size[trunk_geom]
    local = (pos - xpos[trunk_geom]) @ xmat[trunk_geom].reshape(3, 3)
    on_trunk = np.abs(np.sum((local / semi) ** 2, axis=1) - 1.0) < 0.1
    assert on_trunk.any() and np.allclose(pos[on_trunk, 1], 0.0, atol=0.01)
    assert len(_of_color(scene.on_top, COP_COLOR)) == 1  # lying: the CoP, no feet region


def test_files_made_before_contacts_were_kept_draw_the_body_only(run, tmp_path):
    world, *_, text = run
    rows = list(csv.DictReader(io.StringIO(text)))
    old = tmp_path / "old.csv"
    old_columns = [c for c in COLUMNS if c not in CONTACT_COLUMNS]
    with old.open("w", newline="") as f:
        w = csv.DictWriter(f, old_columns, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    from interact.trajectories import trajectory_config, trajectory_from_recording

    for traj in (Trajectory.from_columns(read_trajectory(old), str(old)),
                 trajectory_from_recording(OLD_RECORDING)):
        assert traj.contacts is None
        overlay = PhysicsOverlay.of_config(trajectory_config(traj.source), on=True)
        scene = SceneBuilder(overlay=overlay).build(traj.snapshot(1.0), hud=None)
        assert len(scene.overlay) == 2 * len(traj.ids) and len(scene.on_top) == 0
        assert LEGEND in scene.hud[0][1]
    # some of the contact columns but not all: said in one line
    part = tmp_path / "part.csv"
    with part.open("w", newline="") as f:
        w = csv.DictWriter(f, old_columns + ["cop_x"], extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    with pytest.raises(UserError, match="some contact columns.*missing cop_z"):
        Trajectory.from_columns(read_trajectory(part), str(part))


def test_a_recording_keeps_the_contacts_the_overlay_draws(tmp_path, off):
    """A session records them in /characters/state; they come back as the trajectory's and
    the overlay draws them (the trunk on the floor, after a strong push)."""
    from interact.session import run_session
    from interact.session_config import DeviceEntry, SessionOptions
    from interact.trajectories import trajectory_from_recording

    rec = tmp_path / "push.mcap"
    push = DeviceEntry("mock://impacts?t=0.2&magnitude=strong&h=1.0&pos_deg=0&dir_deg=0")
    run_session(SessionOptions(sim=load_sim_config(), devices=[push], clock="sim", speed=None,
                               duration=2.0, record=str(rec)))
    traj = trajectory_from_recording(rec)
    assert traj.contacts is not None and traj.contacts.normal.shape == (len(traj.t), 1)
    assert traj.contacts.normal[:5].min() > 300  # standing on the floor
    lying = traj.state[:, 0] != "upright"
    assert lying.any() and traj.contacts.normal[lying].max() > 0
    overlay = PhysicsOverlay.of_config(load_sim_config(), on=True)
    images = [image for _, _, image in iter_frames(traj, (240, 180), 30.0, Camera(), samples=0,
                                                   times=[1.9], overlay=overlay)]
    plain = [image for _, _, image in iter_frames(traj, (240, 180), 30.0, Camera(), samples=0,
                                                  times=[1.9])]
    assert np.abs(images[0].astype(float) - plain[0]).mean() > 0.5


def test_render_overlay_changes_the_image(run, tmp_path):
    *_, text = run
    traj = tmp_path / "push.csv"
    traj.write_text(text)
    images = {}
    for name, extra in (("plain", []), ("overlay", ["--overlay"])):
        out = tmp_path / name
        done = subprocess.run([sys.executable, "-m", "interact", "render", traj, "--out",
                               f"{out}/", "--fps", "1", "--size", "160x120", "--samples", "0",
                               "--quiet", "--camera", "azimuth=90,elevation=10", *extra],
                              cwd=REPO, capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        from PIL import Image

        images[name] = np.asarray(Image.open(out / "frame_00001.png"), float)
    assert np.abs(images["overlay"] - images["plain"]).mean() > 0.5
    done = subprocess.run([sys.executable, "-m", "interact", "render", traj, "--config",
                           "x.toml"], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert done.returncode != 0 and "add --overlay" in done.stderr
    assert "Traceback" not in done.stderr


def test_the_o_key_toggles_the_overlay_in_the_window(run, display):
    from render.window import Window

    world, states, _, contacts, _, _ = run
    cam = Camera(target=np.array([2.5, 0.8, 0.0]), distance=6.0, follow=False)
    builder = SceneBuilder(overlay=PhysicsOverlay.of_config(world.cfg))
    snap = _snap(states, contacts, 4)
    with Window((240, 180), camera=cam, builder=builder, visible=True) as win:
        win.show_hud = False  # its fps line changes from frame to frame
        plain = win.draw(snap, capture=True).astype(float)
        assert len(win._scene.overlay) == 0
        win._on_key(win.handle, glfw.KEY_O, 0, glfw.PRESS, 0)
        shown = win.draw(snap, capture=True).astype(float)
        assert len(win._scene.overlay) == 4 and len(win._scene.on_top) > 0
        win.show_hud = True
        win.draw(snap)
        assert any(LEGEND in text for _, text in win._scene.hud)
        assert "o: physics overlay" in win.help_text
        win.show_hud = False
        win._on_key(win.handle, glfw.KEY_O, 0, glfw.PRESS, 0)
        again = win.draw(snap, capture=True).astype(float)
        assert len(win._scene.overlay) == 0 and win.events() == []  # the view's own key
        assert win.error == "GL_NO_ERROR"
    assert np.abs(shown - plain).mean() > 0.5 and np.abs(again - plain).mean() < 0.05
