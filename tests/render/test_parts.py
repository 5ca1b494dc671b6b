"""The renderer's pieces on their own: meshes, camera, picking, the part table, the bench."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from common import rotations as rot
from common.errors import UserError
from interact.cli import main
from render import meshes
from render import scene as S
from render.camera import Camera, parse_camera
from render.character import CharacterModel
from render.font import build_atlas
from render.picking import pick, ray_capsules
from sim.skeleton import forward_kinematics, load_skeleton


@pytest.mark.parametrize("name", ["capsule", "box", "arrow"])
def test_meshes_face_outward(name):
    verts, idx = getattr(meshes, name)()
    p = verts[:, :3] + np.outer(verts[:, 6], [0.0, 3.0, 0.0])  # stretch by side: a long shape
    tri = idx.reshape(-1, 3)
    n = np.cross(p[tri[:, 1]] - p[tri[:, 0]], p[tri[:, 2]] - p[tri[:, 0]])
    area = np.linalg.norm(n, axis=1)
    vn = verts[tri, 3:6].mean(axis=1)
    ok = area > 1e-9  # the capsule's poles have degenerate slivers
    assert (np.einsum("ij,ij->i", n[ok], vn[ok]) > 0).all()
    # closed: the surface encloses a volume (divergence theorem), none missing or doubled
    a, b, c = p[tri[:, 0]], p[tri[:, 1]], p[tri[:, 2]]
    volume = np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6
    assert volume > 0


def test_camera_projects_what_its_rays_hit():
    cam = Camera(target=np.array([1.0, 0.5, -2.0]), azimuth=0.7, elevation=0.3, distance=5.0)
    pts = np.array([[1.0, 0.5, -2.0], [0.0, 1.8, 0.5], [2.0, 0.0, -3.0]])
    px = cam.project(pts, 320, 200)
    assert np.allclose(px[0], [160, 100])
    for p, q in zip(pts, px, strict=True):
        o, d = cam.ray(q[0], q[1], 320, 200)
        t = np.dot(p - o, d)
        assert np.allclose(o + t * d, p, atol=1e-6)


def test_frame_points_keeps_everything_in_view():
    cam = Camera(elevation=math.radians(30))
    pts = np.random.default_rng(1).uniform([-20, 0, -10], [20, 2, 10], (200, 3))
    cam.frame_points(pts, margin=1.0)
    px = cam.project(pts, 1600, 900)
    assert (px >= -1).all() and (px[:, 0] <= 1601).all() and (px[:, 1] <= 901).all()
    # and tight: some point touches an edge of the view
    gaps = [px[:, 0].min(), px[:, 1].min(), 1600 - px[:, 0].max(), 900 - px[:, 1].max()]
    assert min(gaps) < 2


def test_parse_camera():
    cam = parse_camera("azimuth=90,elevation=20,distance=6,fov=50")
    assert cam.azimuth == pytest.approx(math.pi / 2) and cam.distance == 6.0
    assert cam.follow and not cam.auto_distance
    cam = parse_camera("target=1:0.5:2")
    assert np.allclose(cam.target, [1, 0.5, 2]) and not cam.follow
    for bad in ("zoom=2", "distance=-1", "target=1:2", "azimuth", "fov=200"):
        with pytest.raises(UserError, match="--camera"):
            parse_camera(bad)


def test_ray_capsule_distances_are_exact():
    rows = np.concatenate([
        S.capsules([[0, -0.5, 0]], [[0, 0.5, 0]], 0.1, (1, 1, 1)),
        S.ellipsoids([[3.0, 0, 0]], rot.to_matrix(rot.from_axis_angle(
            np.array([0.0, 0, 1]), np.array(0.4))), np.array([0.3, 0.1, 0.2]), (1, 1, 1)),
    ])
    z = np.array([0.0, 0.0, -1.0])
    t = ray_capsules(np.array([0.0, 0.0, 5.0]), z, rows)
    assert t[0] == pytest.approx(4.9) and np.isinf(t[1])
    t = ray_capsules(np.array([0.0, 0.55, 5.0]), z, rows)  # through the top cap
    assert t[0] == pytest.approx(5.0 - math.sqrt(0.01 - 0.05**2))
    assert np.isinf(ray_capsules(np.array([0.11, 0.0, 5.0]), z, rows)[0])
    t = ray_capsules(np.array([3.0, 0.0, 5.0]), z, rows)  # the ellipsoid's z semi-axis
    assert t[1] == pytest.approx(4.8)


def test_pick_names_the_character_and_part_in_front():
    skel = load_skeleton()
    model = CharacterModel(skel)
    r = np.array([[0.0, 0.8, 0.0], [0.0, 0.8, -2.0]])
    rows, owners, casts = model.instances(r, np.tile([1.0, 0, 0, 0], (2, 1)))
    scene = S.Scene()
    scene.add_capsules(rows, owners, casts)
    hit = pick(scene, np.array([0.0, 1.0, 5.0]), np.array([0.0, 0.0, -1.0]))
    assert hit.character == 0 and model.parts.names[hit.part] in ("chest", "spine")
    assert hit.point[2] > 0.05  # on the front of the chest
    assert pick(scene, np.array([5.0, 1.0, 5.0]), np.array([0.0, 0.0, -1.0])) is None
    assert casts.sum() < len(casts)  # small parts inside others cast no shadow


def test_parts_follow_the_joints_they_hang_on():
    skel = load_skeleton()
    model = CharacterModel(skel)
    q = np.zeros((1, skel.n_joints, 4))
    q[..., 0] = 1.0
    k = skel.index("shoulder_l")
    q[0, k] = rot.from_axis_angle(np.array([0.0, 0, 1]), np.array(-math.pi / 2))  # arm out
    t = forward_kinematics(skel, q)
    body = rot.from_axis_angle(np.array([0.0, 1, 0]), np.array(0.5))
    centers, rots = model.part_poses(np.array([[1.0, 0.8, 2.0]]), body[None], t)
    wrist = model.parts.names.index("wrist_l")  # the forearm
    joints_world = (rot.to_matrix(body) @ t[0, :, :3, 3].T).T + [1.0, 0.8, 2.0]
    mid = (joints_world[skel.index("elbow_l")] + joints_world[skel.index("wrist_l")]) / 2
    assert np.allclose(centers[0, wrist], mid, atol=1e-9)
    axis = rots[0, wrist][:, 1]
    bone = joints_world[skel.index("wrist_l")] - joints_world[skel.index("elbow_l")]
    assert abs(np.dot(axis, bone / np.linalg.norm(bone))) == pytest.approx(1.0)
    assert abs(bone[1]) < 0.05  # the arm points sideways now, not down


def test_font_atlas_lays_out_text():
    atlas = build_atlas(15)
    quads = atlas.layout("ab c\nd", 10, 20)
    assert len(quads) == 4  # no quad for the space
    assert quads[3, 1] == pytest.approx(20 + atlas.line_height)  # the new line
    w, h = atlas.measure("ab c\nd")
    assert w == pytest.approx(quads[2, 0] - 10 + atlas.advance[ord("c") - 32])
    assert h == 2 * atlas.line_height
    x0, y0, x1, y1 = (int(v) for v in atlas.white)
    assert (atlas.image[y0:y1, x0:x1] == 255).all()


def test_bench_render_json(capsys):
    assert main(["bench", "render", "--json", "--counts", "1,4", "--seconds", "0.05",
                 "--size", "160x90"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert [r["characters"] for r in result["results"]] == [1, 4]
    assert all(r["fps"] > 0 for r in result["results"])
    assert result["renderer"] and result["size"] == [160, 90]
    assert result["results"][1]["instances"] > result["results"][0]["instances"]
