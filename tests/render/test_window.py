"""The glfw window under X (Xvfb when there is no display), and poking with the mouse."""

from __future__ import annotations

import math
import time

import glfw
import numpy as np
import pytest

import devices
from devices.drivers.mouse import PokeFeed, attach_feed
from interact.channels.samples import message
from render.camera import Camera
from render.mouse import DEFAULT_STIFFNESS, Poker
from render.snapshot import Snapshot
from render.window import Window

SIZE = (200, 150)


def standing(n: int = 1) -> Snapshot:
    r = np.stack([np.arange(n) * 1.5, np.full(n, 0.8), np.zeros(n)], axis=1)
    return Snapshot(t=0.0, r=r, quat=np.tile([1.0, 0, 0, 0], (n, 1)),
                    state=["upright"] * n, behavior=["walk_and_fall"] * n)


def test_window_opens_draws_reads_back_and_closes(display):
    cam = Camera(target=np.array([0.0, 0.8, 0.0]), distance=3.0, follow=False)
    win = Window(SIZE, title="test", camera=cam, visible=True)
    try:
        assert not win.closed
        assert win.gl_renderer
        snap = standing()
        for _ in range(3):
            win.draw(snap)
        with_hud = win.draw(snap, capture=True)
        win.show_hud = False
        image = win.draw(snap, capture=True)
        assert image.shape == (SIZE[1], SIZE[0], 3)
        # the character in the middle, sky on top, floor below; the HUD over a corner
        sky = image[:5].astype(float)
        assert sky[..., 2].mean() > sky[..., 0].mean() + 20  # bluish
        floor = image[-5:].astype(float)
        assert np.abs(floor - floor.mean(axis=2, keepdims=True)).mean() < 12  # grey
        body = cam.project(np.array([0.0, 1.05, 0.0]), *win.renderer.size)
        x, y = np.round(body).astype(int)
        assert np.abs(image[y, x].astype(float) - floor.mean(axis=(0, 1))).sum() > 60
        assert np.abs(with_hud[:20, :60].astype(float) - image[:20, :60]).mean() > 10
        assert win.error == "GL_NO_ERROR"
        # keys become events for the session; flags the HUD shows follow them
        win._on_key(win.handle, glfw.KEY_SPACE, 0, glfw.PRESS, 0)
        win._on_key(win.handle, glfw.KEY_S, 0, glfw.PRESS, 0)
        win._on_key(win.handle, glfw.KEY_R, 0, glfw.PRESS, 0)
        win._on_key(win.handle, glfw.KEY_I, 0, glfw.PRESS, 0)
        assert win.events() == ["pause", "slow", "reset", "impacts"]
        assert win.paused and win.slow and win.events() == []
        # scroll zooms, a drag away from the body orbits the camera
        d0, az0 = win.camera.distance, win.camera.azimuth
        win._on_scroll(win.handle, 0, 2)
        assert win.camera.distance < d0
        win._on_cursor(win.handle, 10, 10)
        win._on_button(win.handle, glfw.MOUSE_BUTTON_LEFT, glfw.PRESS, 0)
        win._on_cursor(win.handle, 60, 10)
        win._on_button(win.handle, glfw.MOUSE_BUTTON_LEFT, glfw.RELEASE, 0)
        assert win.camera.azimuth != pytest.approx(az0) and not win.poker.active
        win._on_key(win.handle, glfw.KEY_ESCAPE, 0, glfw.PRESS, 0)
        assert win.closed and win.events() == ["quit"]
    finally:
        win.close()
    assert win.handle is None
    win.close()  # twice is harmless


def test_scripted_mouse_drag_becomes_force_at_the_picked_body_point(display):
    feed = PokeFeed()
    attach_feed("test-drag", feed)
    cam = Camera(target=np.array([0.0, 0.8, 0.0]), distance=3.0, azimuth=math.radians(20),
                 follow=False)
    dev = devices.open("mouse://test-drag")
    assert dev.info.driver == "mouse" and dev.kind == "force"
    snap = standing(2)
    with Window(SIZE, camera=cam, poker=Poker(feed.send)) as win:
        win.draw(snap)
        fw, fh = win.renderer.size
        # press on the chest of character 0, where it is drawn
        chest = cam.project(np.array([0.0, 1.05, 0.12]), fw, fh)
        win._on_cursor(win.handle, *chest)
        win._on_button(win.handle, glfw.MOUSE_BUTTON_LEFT, glfw.PRESS, 0)
        assert win.poker.active and win.poker.character == 0
        picked_world = snap.r[0] + win.poker.point_body  # upright: S_r is the world's axes
        # the picked point is the drawn surface under the cursor
        assert np.allclose(cam.project(picked_world, fw, fh), chest, atol=0.5)
        eye_dist = np.linalg.norm(picked_world - cam.eye)
        assert 0.0 < np.linalg.norm(picked_world[[0, 2]]) < 0.2 and eye_dist < cam.distance
        # drag 40 px to the left, hold for two frames, release
        win._on_cursor(win.handle, chest[0] - 40, chest[1])
        win.draw(snap)
        win.draw(snap)
        win._on_button(win.handle, glfw.MOUSE_BUTTON_LEFT, glfw.RELEASE, 0)
        assert not win.poker.active
    samples = dev.poll()
    dev.close()
    assert len(samples) >= 4 and all(s.valid for s in samples)
    assert np.allclose(samples[0].force, 0.0) and np.allclose(samples[-1].force, 0.0)
    for s in samples:
        assert s.extras["character"] == 0 and s.extras["frame"] == "world"
        assert np.allclose(s.extras["point_body"], picked_world - snap.r[0])
    # while held: a spring toward the cursor, on the plane facing the camera
    left = -cam.view()[0, :3]
    f = samples[-2].force
    assert np.dot(f, left) / np.linalg.norm(f) > 0.99
    metres = 40 * 2 * cam.distance * math.tan(cam.fov_y / 2) / fh  # 40 px at the target
    assert np.linalg.norm(f) == pytest.approx(DEFAULT_STIFFNESS * metres, rel=0.15)
    # what a recording of the mouse channel keeps
    rec = message(samples[-2], None)
    assert rec["kind"] == "force" and rec["extras"]["point_body"] == pytest.approx(
        list(picked_world - snap.r[0]))


def test_press_off_the_body_does_not_poke(display):
    feed = PokeFeed()
    with Window(SIZE, camera=Camera(follow=False), poker=Poker(feed.send)) as win:
        win.draw(standing())
        win._on_cursor(win.handle, 5, 5)
        win._on_button(win.handle, glfw.MOUSE_BUTTON_LEFT, glfw.PRESS, 0)
        assert not win.poker.active
        win._on_button(win.handle, glfw.MOUSE_BUTTON_LEFT, glfw.RELEASE, 0)
    assert feed.drain() == []


def test_run_window_draws_until_the_time_is_up_and_hands_over_events(display):
    from render.window import run_window

    seen: list[str] = []
    calls = []

    def latest() -> Snapshot:
        calls.append(1)
        if len(calls) == 1:  # the user presses the space bar during the first frame
            win._on_key(win.handle, glfw.KEY_SPACE, 0, glfw.PRESS, 0)
        return standing()

    with Window(SIZE, camera=Camera(follow=False)) as win:
        start = time.perf_counter()
        frames = run_window(win, latest, seen.append, fps=30.0, duration=0.3)
        took = time.perf_counter() - start
    # one frame per snapshot, never faster than fps (how many fit in 0.3 s is the machine's)
    assert 1 <= frames == len(calls) <= 30.0 * took + 1 and took >= 0.3
    assert seen == ["pause"]
