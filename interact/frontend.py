"""What the user looks at while a session runs: the renderer's window, or a live video.

Both run in this (the parent) process and the session in a child (:class:`SessionProcess`),
so drawing never holds the loop's GIL. Each frame takes the latest shared-memory snapshot,
turns it into a :class:`render.snapshot.Snapshot` (characters, force arrows, the proxies of
haptic handles, the HUD) and draws it; window keys become session commands (space:
pause/resume, R: reset, S: slow motion x0.25, I: the paper's impacts on and off, P: replay
the last push (interact.last_push), Esc: stop; O, the physics overlay, is the window's own);
mouse drags reach the session's
``mouse://`` device through a multiprocessing queue (devices/drivers/mouse.py feeds). The
window reloads the keyframe set and the session config when they are saved
(render.live_keyframes, interact.live_config).

The impacts key is the paper's experiment (§6.2, Figure 9) on the live character: a
``mock://random-impacts`` device in the session from the start, armed by the ``impacts``
command (:attr:`interact.session.DeviceEntry.armed_by`): closed until the key, then opened
(its script starts then: the 54 conditions shuffled, one impact every 3 s), routed and
recorded like any other device; the key again closes it.
"""

from __future__ import annotations

import os
import time
from dataclasses import replace
from typing import Any

import numpy as np

from common.errors import UserError
from interact.loop_snapshot import COUPLED, NO_PROXY, RELEASED, LoopSnapshot
from interact.process import SessionProcess
from interact.session import SessionResult
from interact.session_config import DeviceEntry, SessionOptions
from sim.state import BEHAVIOR_NAMES, STATE_NAMES

MOUSE_URL = "mouse://default"
IMPACTS_COMMAND = "impacts"
# the paper's experiment: Figure 9's conditions in random order, the first 1 s after the key
IMPACTS_URL = "mock://random-impacts?start=1&interval=3"
IMPACTS_LABEL = "paper's impacts (I)"
FPS = 60.0
NOTE_S = 4.0  # s a note of the window's stays on the HUD


def display_available() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def window_available() -> bool:
    """A display is set and a glfw OpenGL 3.3 window opens on it."""
    if not display_available():
        return False
    from render.window import can_open

    return can_open()


def status_lines(s: LoopSnapshot, labels: dict[int, str] | None = None) -> list[str]:
    """HUD lines: loop rate, lateness, overruns, and each device's state and rate (a
    handle's coupling and the force it is sent). ``labels`` name devices (by index)."""
    of = f" of {s.target_rate_hz:.0f}" if s.target_rate_hz else ""
    lines = [f"loop {s.loop_rate_hz:6.0f}{of} Hz  late p99 {s.lateness_p99_us:4.0f} us  "
             f"overruns {s.overruns}"]
    names = [d.get("name", "") for d in s.status.get("devices", [])]
    labels = labels or {}
    for i in range(len(s.connected)):
        name = labels.get(i) or (names[i] if i < len(names) else f"device {i}")
        if s.device_off[i]:
            state = "off"
        else:
            state = ("ok" if s.connected[i] else "DISCONNECTED") + \
                f" {s.device_rate_hz[i]:.0f} Hz"
        if s.proxy_state[i] == COUPLED:
            state += f"  coupled, force {np.linalg.norm(s.feedback[i]):.1f} N"
        elif s.proxy_state[i] == RELEASED:
            state += "  released"
        lines.append(f"{name[:40]}: {state}")
    if s.replaying:
        lines.append(f"replaying the last push (from t = {s.push_t:.2f} s), replay "
                     f"{s.replays} (P: again)")
    return lines


def render_snapshot(s: LoopSnapshot, labels: dict[int, str] | None = None,
                    hint: list[str] | None = None) -> Any:
    """The renderer's snapshot of ours (render.snapshot.Snapshot); ``hint`` lines go under
    the status lines."""
    from render.snapshot import Snapshot

    has_proxy = s.proxy_state != NO_PROXY
    return Snapshot(t=s.sim_time, r=s.r, quat=s.quat, rdot=s.rdot, theta=s.theta,
                    state=[STATE_NAMES[k] for k in s.state.tolist()],
                    behavior=[BEHAVIOR_NAMES[k] for k in s.behavior.tolist()],
                    force=s.force, point=s.point, contacts=s.contacts,
                    proxy=s.proxy[has_proxy] if has_proxy.any() else None,
                    proxy_radius=s.proxy_radius[has_proxy],
                    status=status_lines(s, labels) + (hint or []))


def physics_overlay(opts: SessionOptions, on: bool) -> Any:
    """The physics overlay (render.overlay) of the session's world, shown from the start
    when ``on`` (the window's O key toggles it)."""
    from render.overlay import PhysicsOverlay

    return PhysicsOverlay.of_config(opts.sim, on=on)


def keyframe_poser(keyframes: str | None = None) -> Any:
    """The pose source of the window and the live video: the keyframe set ``keyframes``
    (default: the shipped one); a set that does not load is a one-line error."""
    from render.snapshot import KeyframePoser

    return KeyframePoser(keyframes)


def with_window_devices(opts: SessionOptions, impacts_url: str = IMPACTS_URL) -> SessionOptions:
    """Add the window's own devices: ``mouse://`` (unless the user listed one) and the
    impacts key's random impacts, armed by the ``impacts`` command (unless one is)."""
    extra = []
    if not any(e.url.startswith("mouse://") for e in opts.devices):
        extra.append(DeviceEntry(MOUSE_URL))
    if not any(e.armed_by == IMPACTS_COMMAND for e in opts.devices):
        extra.append(DeviceEntry(impacts_url, armed_by=IMPACTS_COMMAND))
    return replace(opts, devices=[*opts.devices, *extra]) if extra else opts


def mouse_feeds(opts: SessionOptions) -> list[str]:
    """The feed names of the session's ``mouse://FEED`` devices."""
    return sorted({e.url.split("://", 1)[1].split("?")[0] or "default"
                   for e in opts.devices if e.url.startswith("mouse://")})


class LiveView:
    """The window on a running :class:`SessionProcess`: :meth:`frame` draws its latest
    snapshot and turns the user's keys into commands; :meth:`run` does so at ``FPS``."""

    def __init__(self, proc: SessionProcess, size: tuple[int, int] = (1280, 720),
                 title: str = "interact run", hint: list[str] | None = None,
                 visible: bool = True, keyframes: str | None = None,
                 overlay: bool = False) -> None:
        from devices.drivers.mouse import PokeFeed
        from interact.live_config import LiveConfig
        from render.live_keyframes import LiveKeyframes
        from render.mouse import Poker
        from render.snapshot import SceneBuilder
        from render.window import Window

        self.proc = proc
        self.hint = hint or []
        self.impacts = [i for i, e in enumerate(proc.opts.devices)
                        if e.armed_by == IMPACTS_COMMAND]
        self.labels = dict.fromkeys(self.impacts, IMPACTS_LABEL)
        feeds = sorted(proc.feeds)
        self.local = PokeFeed()  # pokes nobody routes (no mouse device) are drained, dropped
        poker = Poker((PokeFeed(proc.feed_queue(feeds[0])) if feeds else self.local).send)
        self.keyframes = LiveKeyframes(keyframes)  # edited, saved and reloaded while it runs
        self.config = LiveConfig(proc.opts.sim)  # the session config, likewise
        self.overlay = physics_overlay(proc.opts, overlay)
        self.win = Window(size, title=title, builder=SceneBuilder(skeleton=self._skeleton(),
                                                                  overlay=self.overlay),
                          poker=poker, visible=visible)
        self.last: LoopSnapshot | None = None
        self.drawn: Any = None  # the last render snapshot drawn
        self.slow = False
        self.frames = 0
        self._note = ("", 0.0)  # a line for the HUD, until a time (time.monotonic)

    def frame(self) -> None:
        snap = self.proc.snapshot()
        self.keyframes.poll()
        cmd = self.config.poll()
        if cmd is not None:
            self.proc.send(cmd)
        skel = self._skeleton()
        if skel is not None and skel is not self.win.builder.skeleton:
            from render.snapshot import SceneBuilder

            self.win.builder = SceneBuilder(skeleton=skel,  # the reloaded set's skeleton
                                            overlay=self.overlay)
        if snap is not None:
            self.last = snap
            self.win.paused = snap.paused  # the HUD says what the session does
            az = self.win.camera.azimuth
            self.keyframes.follow(snap.pushes, snap.replays, snap.replaying)
            note, until = self._note
            hint = self.hint + ([note] if note and time.monotonic() < until else []) + \
                self.config.hud()
            self.drawn = self.keyframes.pose(render_snapshot(snap, self.labels, hint),
                                             np.array([np.cos(az), 0.0, -np.sin(az)]))
            self.win.draw(self.drawn)
            self.frames += 1
        self.local.drain()
        for e in self.win.events():
            self._on_event(e)

    def _skeleton(self) -> Any:
        poser = self.keyframes.poser
        return None if poser is None else poser.skeleton

    def _on_event(self, e: str) -> None:
        send = self.proc.send
        if e == "ghost":
            self.keyframes.toggle_ghost()
        elif e == "pause":
            send("resume" if self.last is not None and self.last.paused else "pause")
        elif e == "reset":
            send("reset")
        elif e == "slow":
            self.slow = not self.slow
            send("speed 0.25" if self.slow else "speed 1")
        elif e == IMPACTS_COMMAND and self.impacts:
            send(IMPACTS_COMMAND)
        elif e == "replay":
            send("replay")
            if self.last is None or not self.last.pushes:
                self._note = ("no push to replay yet: push a character first",
                              time.monotonic() + NOTE_S)
        elif e == "quit":
            send("stop")

    def run(self, duration: float | None = None) -> None:
        """Frames until the window closes or the session ends (or ``duration`` s pass)."""
        period = 1.0 / FPS
        start = time.perf_counter()
        while not self.win.closed and self.proc.running and (
                duration is None or time.perf_counter() - start < duration):
            t = time.perf_counter()
            self.frame()
            delay = period - (time.perf_counter() - t)
            if delay > 0:
                time.sleep(delay)

    def close(self) -> None:
        self.win.close()

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def run_windowed(opts: SessionOptions, live: bool = True, title: str = "interact run",
                 hint: list[str] | None = None, keyframes: str | None = None,
                 overlay: bool = False) -> SessionResult | None:
    """The session in a child process, the window here; returns when either ends.
    ``live``: add the window's devices (the mouse, the impacts key); not for replays, which
    replay what was recorded. ``keyframes``: the keyframe set that poses the characters;
    ``overlay``: the physics overlay on from the start."""
    if live:
        opts = with_window_devices(opts)
    keyframe_poser(keyframes)  # a bad set is refused before the session starts
    proc = SessionProcess(opts, feeds=mouse_feeds(opts)).start()
    try:
        with LiveView(proc, title=title, hint=hint, keyframes=keyframes,
                      overlay=overlay) as view:
            view.run()
    finally:
        result = proc.stop()  # also on Ctrl-C here: the child closes its recording
        proc.close()
    return _checked(proc, result)


def run_video(opts: SessionOptions, path: str, keyframes: str | None = None,
              overlay: bool = False) -> SessionResult | None:
    """The session in a child process; here, its snapshots rendered headless into ``path``
    (posed by the keyframe set ``keyframes``, with the physics ``overlay`` if asked)."""
    from render.live import LiveVideo

    # the video first: an output that cannot be written is refused before the session runs
    with LiveVideo(path, fps=FPS, pose_fn=keyframe_poser(keyframes),
                   overlay=physics_overlay(opts, overlay)) as video:
        proc = SessionProcess(opts).start()
        try:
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
