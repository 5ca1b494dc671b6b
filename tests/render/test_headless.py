"""Headless frames: the rest pose where the skeleton projects, the floor, shadows, the HUD."""

from __future__ import annotations

import math

import numpy as np

from render.camera import Camera
from render.scene import Scene, spheres
from render.snapshot import SceneBuilder, Snapshot
from sim.skeleton import load_skeleton

W, H = 240, 180


def silhouette(off, scene: Scene, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """(image, mask of pixels where something nearer than the floor was drawn)."""
    off.render(Scene(), camera)
    floor = off.read_depth()
    image = off.render(scene, camera).copy()
    depth = off.read_depth()
    return image, depth < floor - 1e-7


def rest_snapshot() -> Snapshot:
    return Snapshot(t=0.0, r=np.array([[0.0, 0.8, 0.0]]), quat=np.array([[1.0, 0, 0, 0]]))


def test_rest_pose_covers_the_projected_skeleton_and_floor_shows(off):
    cam = Camera(target=np.array([0.0, 0.75, 0.0]), distance=3.2,
                 azimuth=math.radians(30), elevation=math.radians(10))
    image, mask = silhouette(off, SceneBuilder().build(rest_snapshot(), hud=[]), cam)
    assert off.error == "GL_NO_ERROR"

    skel = load_skeleton()
    joints = skel.rest_positions() + [0.0, 0.8, 0.0]  # S_r is at the centre of mass
    px = cam.project(joints, W, H)
    # every joint of the skeleton is inside the drawn body
    cols, rows = np.round(px[:, 0]).astype(int), np.round(px[:, 1]).astype(int)
    near = np.zeros_like(mask)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            near |= np.roll(np.roll(mask, dy, 0), dx, 1)
    assert near[rows, cols].all()
    # the silhouette spans soles to crown, and is no wider than the skeleton plus flesh
    ys, xs = np.nonzero(mask)
    ground = joints * [1.0, 0.0, 1.0] + [0.0, 0.0, 0.04]  # under each joint (shoes reach on)
    soles = cam.project(ground, W, H)[:, 1].max()
    crown = cam.project(np.array([0.0, skel.height, 0.0]), W, H)[1]
    assert abs(ys.max() - soles) <= 3 and abs(ys.min() - crown) <= 3
    flesh = 0.2 / cam.distance * (H / 2) / math.tan(cam.fov_y / 2)  # 20 cm in pixels
    assert px[:, 0].min() - flesh <= xs.min() <= px[:, 0].min()
    assert px[:, 0].max() <= xs.max() <= px[:, 0].max() + flesh
    # a body, not a box: arms and legs leave much of the bounding box empty
    box = (ys.max() - ys.min() + 1) * (xs.max() - xs.min() + 1)
    assert 0.3 < mask.sum() / box < 0.75

    # the floor: drawn below the horizon (depth < 1), grey, lit; the sky above it
    off.render(Scene(), cam)
    floor_depth = off.read_depth()
    assert (floor_depth[-10:] < 1.0).all() and (floor_depth[:5] == 1.0).all()
    floor_px = image[-25:][~mask[-25:]].astype(float)
    assert floor_px.mean() > 110
    assert np.abs(floor_px - floor_px.mean(axis=1, keepdims=True)).mean() < 12  # grey


def test_soft_shadow_darkens_and_tightens_as_a_body_nears_the_floor(off):
    cam = Camera(target=np.array([0.0, 0.3, 0.0]), distance=4.0, elevation=math.radians(35))

    def darkest_floor(height: float) -> float:
        scene = Scene()
        scene.add_capsules(spheres([[0.0, height, 0.0]], 0.25, (0.5, 0.5, 0.5)))
        image, mask = silhouette(off, scene, cam)
        lum = image.astype(float).mean(axis=2)
        return float(lum[~mask].min())

    off.render(Scene(), cam)
    bare = float(off.render(Scene(), cam).astype(float).mean(axis=2).min())
    low, high = darkest_floor(0.26), darkest_floor(1.6)
    assert low < high < bare - 5  # a shadow in both, deepest where the body nearly touches


def test_hud_text_is_drawn_on_a_panel(off):
    cam = Camera()
    builder = SceneBuilder()
    snap = rest_snapshot()
    plain = off.render(builder.build(snap, hud=[]), cam).astype(float)
    with_hud = off.render(builder.build(snap), cam).astype(float)
    region = np.abs(with_hud - plain).sum(axis=2)[:40, :120]
    assert (region > 30).mean() > 0.3  # the panel darkens the corner
    lum = with_hud[:40, :120].mean(axis=2)
    assert (lum > 200).sum() > 20  # and light glyphs sit on it
    assert off.error == "GL_NO_ERROR"


def test_extra_rigid_bodies_are_drawn_where_the_world_puts_them(off):
    from common.rotations import from_axis_angle
    from sim.config import ObjectConfig

    objs = [ObjectConfig("crate", "box", (0.2, 0.2, 0.2), 5.0, (1.0, 0.2, 0.0), 0.8),
            ObjectConfig("ball", "sphere", (0.15,), 1.0, (-1.0, 0.15, 0.0), 0.8)]
    pos = np.array([[1.0, 0.2, 0.0], [-1.0, 0.15, 0.0]])
    quat = np.stack([from_axis_angle(np.array([0.0, 1, 0]), np.array(0.6)),
                     np.array([1.0, 0, 0, 0])])
    snap = Snapshot(t=0.0, r=np.zeros((0, 3)), quat=np.zeros((0, 4)), objects=(pos, quat, objs))
    cam = Camera(target=np.array([0.0, 0.2, 0.0]), distance=4.0, follow=False)
    _, mask = silhouette(off, SceneBuilder().build(snap, hud=[]), cam)
    for p, size in ((pos[0], 0.2), (pos[1], 0.15)):
        x, y = np.round(cam.project(p, W, H)).astype(int)
        assert mask[y, x]
        edge = cam.project(p + [0.0, size * 1.6, 0.0], W, H)  # above it: floor or sky
        assert not mask[int(edge[1]), int(edge[0])]
    assert not mask[H // 2, W // 2]  # nothing between them
