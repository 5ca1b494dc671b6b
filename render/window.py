"""The on-screen view: a glfw window that draws the latest snapshot it is given.

The window never steps the simulation. The live session gives it a :class:`Snapshot` each
frame (:meth:`Window.draw`) and reads back what the user asked for (:meth:`Window.events`:
``pause``, ``reset``, ``slow``, ``impacts``, ``ghost``, ``replay``, ``quit``); the session
decides what they mean.
Mouse: drag a character to push it (a spring from the picked body point to the cursor, sent
as ``mouse://`` samples through a :class:`render.mouse.Poker`), drag elsewhere (or with the
right button) to orbit, middle-drag to pan, scroll to zoom.
Keys: Space pause, R reset, S slow motion, H HUD, F follow, C camera home, O the physics
overlay (render.overlay: the body MuJoCo simulates, its contacts, the centre of pressure), I
the paper's impacts, G the ghost of the previous keyframe set, P replay the last push, Esc/Q
quit; a caller may give its own key map (``keys``: key -> event name), help line and extra HUD
blocks (``overlay``), as the participant study does.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable

import glfw
import moderngl
import numpy as np

from common.errors import UserError
from render.camera import Camera
from render.mouse import Poker
from render.offscreen import RenderTarget, release_egl_current
from render.overlay import LEGEND
from render.renderer import Renderer
from render.scene import Scene
from render.snapshot import SceneBuilder, Snapshot, hud_blocks

HELP = ("drag body: push   drag: orbit   middle: pan   scroll: zoom\n"
        "space: pause   r: reset   s: slow motion   i: impacts   p: replay push   g: ghost\n"
        "h: HUD   f: follow   c: camera   o: physics overlay   esc: quit")
ORBIT_RAD_PER_PX = 0.006
SLOW_FACTOR = 0.25

_KEYS = {
    glfw.KEY_SPACE: "pause", glfw.KEY_R: "reset", glfw.KEY_S: "slow", glfw.KEY_I: "impacts",
    glfw.KEY_ESCAPE: "quit", glfw.KEY_Q: "quit", glfw.KEY_H: "hud", glfw.KEY_F: "follow",
    glfw.KEY_C: "camera", glfw.KEY_G: "ghost", glfw.KEY_P: "replay", glfw.KEY_O: "overlay",
}


def _gl33_hints(visible: bool) -> None:
    glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
    glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
    glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
    glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
    glfw.window_hint(glfw.VISIBLE, visible)


def _init_glfw(tries: int = 8) -> bool:
    """``glfw.init``, tried again a few times: right after a window closed, a busy X server
    may refuse the next connection for a moment (seen under Xvfb on a loaded machine)."""
    for k in range(tries):
        with warnings.catch_warnings():  # pyGLFW warns on each refusal; the caller says it
            warnings.simplefilter("ignore")
            if glfw.init():
                return True
        time.sleep(0.02 * (k + 1))
    return False


def can_open() -> bool:
    """Whether a :class:`Window` can open here: glfw starts on the display and gives an
    OpenGL 3.3 core context (a hidden 16 x 16 probe, closed at once)."""
    with warnings.catch_warnings():  # pyGLFW warns about what we only ask
        warnings.simplefilter("ignore")
        if not _init_glfw():
            return False
        try:
            _gl33_hints(visible=False)
            handle = glfw.create_window(16, 16, "interact probe", None, None)
            if not handle:
                return False
            glfw.destroy_window(handle)
            return True
        finally:
            glfw.terminate()


class Window:
    """A glfw window with an orbit camera, HUD and mouse poking; use as a context manager."""

    def __init__(self, size: tuple[int, int] = (1280, 720), title: str = "interact",
                 camera: Camera | None = None, builder: SceneBuilder | None = None,
                 poker: Poker | None = None, samples: int = 0, visible: bool = True,
                 keys: dict[int, str] | None = None, help_text: str = HELP) -> None:
        if not _init_glfw():
            raise UserError("cannot open a window: no display (set DISPLAY, run under "
                            "xvfb-run, or use --headless)")
        _gl33_hints(visible)
        self.handle = glfw.create_window(int(size[0]), int(size[1]), title, None, None)
        if not self.handle:
            glfw.terminate()
            raise UserError("cannot open a window: glfw could not create an OpenGL 3.3 "
                            "context on this display")
        release_egl_current()
        glfw.make_context_current(self.handle)
        glfw.swap_interval(0)  # the caller paces frames (run_window, the session frontend)
        self.ctx = moderngl.create_context()
        # multisampled or captured frames are drawn offscreen and blitted to the window:
        # reading the default framebuffer back is an error in some core-profile drivers
        self.samples = samples
        self.target = RenderTarget(self.ctx, glfw.get_framebuffer_size(self.handle), samples)
        self.renderer = Renderer(self.ctx, self.target.size)
        self.home = camera or Camera()
        self.camera = self.home.copy()
        self.builder = builder or SceneBuilder()
        self.poker = poker or Poker()
        self.paused = False
        self.slow = False
        self.show_hud = True
        # what each key asks for (names beyond the view's own become events as they are),
        # the help line at the bottom, and HUD blocks the caller adds
        self.keys = _KEYS if keys is None else keys
        self.help_text = help_text
        self.overlay: list[tuple[str, str]] = []
        self._events: list[str] = []
        self._drag: str | None = None  # "poke", "orbit", "pan"
        self._cursor = (0.0, 0.0)
        self._scene = Scene()
        self._snap: Snapshot | None = None
        self._frame_times: list[float] = []
        glfw.set_mouse_button_callback(self.handle, self._on_button)
        glfw.set_cursor_pos_callback(self.handle, self._on_cursor)
        glfw.set_scroll_callback(self.handle, self._on_scroll)
        glfw.set_key_callback(self.handle, self._on_key)
        self.gl_renderer = str(self.ctx.info["GL_RENDERER"])
        glfw.make_context_current(None)  # current only while drawing (see offscreen.py)

    # ----------------------------------------------------------------- drawing
    @property
    def closed(self) -> bool:
        return self.handle is None or glfw.window_should_close(self.handle)

    @property
    def fps(self) -> float:
        """Frames drawn per second over the last second or so."""
        ft = self._frame_times
        return (len(ft) - 1) / (ft[-1] - ft[0]) if len(ft) > 1 and ft[-1] > ft[0] else 0.0

    def draw(self, snap: Snapshot, capture: bool = False) -> np.ndarray | None:
        """Draw ``snap`` and show it; with ``capture`` also return the frame (H, W, 3)."""
        release_egl_current()
        glfw.make_context_current(self.handle)
        try:
            return self._draw(snap, capture)
        finally:
            glfw.make_context_current(None)

    @property
    def error(self) -> str:
        """OpenGL's error flag (``GL_NO_ERROR`` when all went well)."""
        release_egl_current()
        glfw.make_context_current(self.handle)
        try:
            return self.ctx.error
        finally:
            glfw.make_context_current(None)

    def _draw(self, snap: Snapshot, capture: bool) -> np.ndarray | None:
        now = time.perf_counter()
        self._frame_times = [t for t in self._frame_times if now - t < 1.0] + [now]
        self.poker.update(snap, time.perf_counter_ns())
        snap.poke = self.poker.visual()
        if self.camera.follow and snap.n:
            c = np.asarray(snap.r, float).mean(axis=0)
            target = np.array(self.camera.target, float)
            target[[0, 2]] += 0.1 * (c[[0, 2]] - target[[0, 2]])
            self.camera.target = target
        flags = [f"{self.fps:.0f} fps"]
        if self.paused:
            flags.append("PAUSED")
        if self.slow:
            flags.append(f"slow motion x{SLOW_FACTOR:g}")
        if self.builder.overlay_on:
            flags.append(LEGEND)
        hud = (hud_blocks(snap, flags) + [("bottom-left", self.help_text)] + self.overlay
               if self.show_hud else [])
        self._scene = self.builder.build(snap, hud)
        self._snap = snap
        size = tuple(glfw.get_framebuffer_size(self.handle))
        if size != self.target.size and min(size) > 0:
            self.target.release()
            self.target = RenderTarget(self.ctx, size, self.samples)
            self.renderer.resize(size)
        image = None
        if self.samples or capture:
            self.renderer.draw(self._scene, self.camera, self.target.fbo)
            self.target.resolve()
            image = self.target.read().copy() if capture else None
            self.ctx.copy_framebuffer(self.ctx.screen, self.target.resolved)
        else:  # straight to the window: saves the blit, a few ms on a software renderer
            self.renderer.draw(self._scene, self.camera, self.ctx.screen)
        self.renderer.check_error()
        glfw.swap_buffers(self.handle)
        glfw.poll_events()
        return image

    def events(self) -> list[str]:
        """What the user asked for since the last call, oldest first."""
        out, self._events = self._events, []
        return out

    def close(self) -> None:
        if self.handle is not None:
            self.poker.release(time.perf_counter_ns())
            release_egl_current()
            glfw.make_context_current(self.handle)
            self.ctx.release()
            glfw.make_context_current(None)
            glfw.destroy_window(self.handle)
            self.handle = None
            glfw.terminate()

    def __enter__(self) -> Window:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ----------------------------------------------------------------- input
    def _pixels(self, x: float, y: float) -> tuple[float, float]:
        """Window (screen) coordinates -> framebuffer pixels (they differ on HiDPI)."""
        ww, wh = glfw.get_window_size(self.handle)
        fw, fh = glfw.get_framebuffer_size(self.handle)
        return x * fw / max(ww, 1), y * fh / max(wh, 1)

    def _ray(self, x: float, y: float) -> tuple[np.ndarray, np.ndarray]:
        px, py = self._pixels(x, y)
        w, h = self.renderer.size
        return self.camera.ray(px, py, w, h)

    def _on_button(self, _win, button: int, action: int, _mods: int) -> None:
        x, y = self._cursor
        if action == glfw.PRESS:
            if button == glfw.MOUSE_BUTTON_LEFT and self._snap is not None:
                o, d = self._ray(x, y)
                view = np.asarray(self.camera.target, float) - self.camera.eye
                if self.poker.press(self._scene, self._snap, o, d, view,
                                    time.perf_counter_ns()):
                    self._drag = "poke"
                    return
            self._drag = "pan" if button == glfw.MOUSE_BUTTON_MIDDLE else "orbit"
        elif action == glfw.RELEASE:
            if self._drag == "poke":
                self.poker.release(time.perf_counter_ns())
            self._drag = None

    def _on_cursor(self, _win, x: float, y: float) -> None:
        dx, dy = x - self._cursor[0], y - self._cursor[1]
        self._cursor = (x, y)
        if self._drag == "poke":
            self.poker.drag(*self._ray(x, y))
        elif self._drag == "orbit":
            self.camera.orbit(-dx * ORBIT_RAD_PER_PX, dy * ORBIT_RAD_PER_PX)
        elif self._drag == "pan":
            view = self.camera.view()
            scale = self.camera.distance * 2 * math.tan(self.camera.fov_y / 2)
            scale /= max(self.renderer.size[1], 1)
            self.camera.target = (np.asarray(self.camera.target, float)
                                  - view[0, :3] * dx * scale + view[1, :3] * dy * scale)
            self.camera.follow = False

    def _on_scroll(self, _win, _dx: float, dy: float) -> None:
        self.camera.zoom(0.9 ** dy)

    def _on_key(self, _win, key: int, _scancode: int, action: int, _mods: int) -> None:
        if action != glfw.PRESS or key not in self.keys:
            return
        what = self.keys[key]
        if what == "pause":
            self.paused = not self.paused
        elif what == "slow":
            self.slow = not self.slow
        elif what == "hud":
            self.show_hud = not self.show_hud
            return
        elif what == "overlay":
            self.builder.overlay.on = not self.builder.overlay_on
            return
        elif what == "follow":
            self.camera.follow = not self.camera.follow
            return
        elif what == "camera":
            self.camera = self.home.copy()
            return
        elif what == "quit":
            glfw.set_window_should_close(self.handle, True)
        self._events.append(what)


def run_window(window: Window, latest: Callable[[], Snapshot | None],
               on_event: Callable[[str], None] | None = None, fps: float = 60.0,
               duration: float | None = None) -> int:
    """Draw ``latest()`` at up to ``fps`` until the window closes (or ``duration`` s pass),
    handing each user event to ``on_event``. Returns the number of frames drawn."""
    period = 1.0 / fps
    start = next_t = time.perf_counter()
    frames = 0
    while not window.closed and (duration is None or time.perf_counter() - start < duration):
        snap = latest()
        if snap is not None:
            window.draw(snap)
            frames += 1
        else:
            glfw.poll_events()
        for e in window.events():
            if on_event is not None:
                on_event(e)
        next_t += period
        delay = next_t - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        else:
            next_t = time.perf_counter()
    return frames
