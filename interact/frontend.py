"""What the user looks at while a session runs: the renderer's window, or a live video.

Both run in this (the parent) process and the session in a child (:class:`SessionProcess`),
so drawing never holds the loop's GIL. Each frame takes the latest shared-memory snapshot,
turns it into a :class:`render.snapshot.Snapshot` (characters, force arrows, the proxies of
haptic handles, the HUD) and draws it; window keys become session
commands (space: pause/resume, R: reset, S: slow motion x0.25, Esc: stop); mouse drags reach
the session's ``mouse://`` device through a multiprocessing queue (render.mouse feeds).
"""

from __future__ import annotations

import os
import time
from typing import Any

import numpy as np

from interact.errors import UserError
from interact.session import DeviceEntry, SessionOptions, SessionProcess, SessionResult
from interact.snapshot import COUPLED, NO_PROXY, RELEASED, Snapshot
from sim.state import BEHAVIOR_NAMES, STATE_NAMES

MOUSE_URL = "mouse://default"
FPS = 60.0


def display_available() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def status_lines(s: Snapshot) -> list[str]:
    """HUD lines: loop rate, lateness, overruns, and each device's state and rate (a
    handle's coupling and the force it is sent)."""
    lines = [f"loop {s.loop_rate_hz:6.0f} Hz  late p99 {s.lateness_p99_us:4.0f} us  "
             f"overruns {s.overruns}" + ("  PAUSED" if s.paused else "")]
    names = [d.get("name", "") for d in s.status.get("devices", [])]
    for i in range(len(s.connected)):
        name = names[i] if i < len(names) else f"device {i}"
        state = ("ok" if s.connected[i] else "DISCONNECTED") + f" {s.device_rate_hz[i]:.0f} Hz"
        if s.proxy_state[i] == COUPLED:
            state += f"  coupled, force {np.linalg.norm(s.feedback[i]):.1f} N"
        elif s.proxy_state[i] == RELEASED:
            state += "  released"
        lines.append(f"{name[:40]}: {state}")
    return lines


def render_snapshot(s: Snapshot) -> Any:
    """The renderer's snapshot of ours (render.snapshot.Snapshot)."""
    from render.snapshot import Snapshot as RenderSnapshot

    has_proxy = s.proxy_state != NO_PROXY
    return RenderSnapshot(t=s.sim_time, r=s.r, quat=s.quat, rdot=s.rdot, theta=s.theta,
                          state=[STATE_NAMES[k] for k in s.state.tolist()],
                          behavior=[BEHAVIOR_NAMES[k] for k in s.behavior.tolist()],
                          force=s.force, point=s.point,
                          proxy=s.proxy[has_proxy] if has_proxy.any() else None,
                          proxy_radius=s.proxy_radius[has_proxy], status=status_lines(s))


def _pose_fn() -> Any:
    """The keyframe poser if the default keyframe set loads, else the rest pose (None)."""
    try:
        from render.snapshot import KeyframePoser

        return KeyframePoser()
    except Exception:  # noqa: BLE001 - a missing or broken set: draw the rest pose
        return None


def with_mouse(opts: SessionOptions) -> SessionOptions:
    """Add the window's ``mouse://`` device unless the user already listed one."""
    if any(e.url.startswith("mouse://") for e in opts.devices):
        return opts
    from dataclasses import replace

    return replace(opts, devices=[*opts.devices, DeviceEntry(MOUSE_URL)])


def run_windowed(opts: SessionOptions, mouse: bool = True) -> SessionResult | None:
    """The session in a child process, the window here; returns when either ends.
    ``mouse``: add the ``mouse://`` device (not for replays, which replay what was recorded)."""
    from render.mouse import PokeFeed, Poker
    from render.snapshot import SceneBuilder
    from render.window import Window

    if mouse:
        opts = with_mouse(opts)
    feeds = sorted({e.url.split("://", 1)[1].split("?")[0] or "default"
                    for e in opts.devices if e.url.startswith("mouse://")})
    proc = SessionProcess(opts, feeds=feeds).start()
    try:
        local = PokeFeed()  # pokes nobody routes (no mouse device) are drained and dropped
        poker = Poker(PokeFeed(proc.feed_queue(feeds[0])) if feeds else local)
        with Window(builder=SceneBuilder(pose_fn=_pose_fn()), poker=poker,
                    title="interact run") as win:
            paused = slow = False
            period = 1.0 / FPS
            while not win.closed and proc.running:
                t = time.perf_counter()
                snap = proc.snapshot()
                if snap is not None:
                    win.draw(render_snapshot(snap))
                local.drain()
                for e in win.events():
                    if e == "pause":
                        paused = not paused
                        proc.send("pause" if paused else "resume")
                    elif e == "reset":
                        proc.send("reset")
                    elif e == "slow":
                        slow = not slow
                        proc.send("speed 0.25" if slow else "speed 1")
                    elif e == "quit":
                        proc.send("stop")
                delay = period - (time.perf_counter() - t)
                if delay > 0:
                    time.sleep(delay)
    finally:
        result = proc.stop()  # also on Ctrl-C here: the child closes its recording
        proc.close()
    return _checked(proc, result)


def run_video(opts: SessionOptions, path: str) -> SessionResult | None:
    """The session in a child process; here, its snapshots rendered headless into ``path``."""
    from render.live import LiveVideo

    proc = SessionProcess(opts).start()
    try:
        with LiveVideo(path, fps=FPS, pose_fn=_pose_fn()) as video:
            while proc.running:
                snap = proc.snapshot()
                if snap is not None and video.due(snap.sim_time):
                    video.write(render_snapshot(snap))
                else:
                    time.sleep(0.002)
    finally:
        result = proc.stop()
        proc.close()
    return _checked(proc, result)


def _checked(proc: SessionProcess, result: SessionResult | None) -> SessionResult | None:
    if result is None and proc.error:
        raise UserError(proc.error)
    return result
