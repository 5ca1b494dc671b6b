"""Headless rendering: an EGL standalone context, an offscreen (multisampled) framebuffer,
PNG frames and MP4 video through imageio-ffmpeg's bundled ffmpeg."""

from __future__ import annotations

import contextlib
import ctypes
import functools
from collections.abc import Iterator
from pathlib import Path

import moderngl
import numpy as np

from common.errors import UserError
from common.paths import cannot_write, discard, finish_partial, partial_path
from render.camera import Camera
from render.renderer import Renderer
from render.scene import Scene


@functools.cache
def _egl() -> ctypes.CDLL | None:
    try:
        lib = ctypes.CDLL("libEGL.so.1")
    except OSError:
        return None
    lib.eglGetCurrentDisplay.restype = ctypes.c_void_p
    lib.eglMakeCurrent.argtypes = [ctypes.c_void_p] * 4
    return lib


def release_egl_current() -> None:
    """Leave no EGL context current on this thread. libglvnd refuses to make a GLX context
    (the window's) current on a thread that still has an EGL one, and the reverse; so every
    headless context here is made current only while it is used."""
    lib = _egl()
    dpy = lib.eglGetCurrentDisplay() if lib is not None else None
    if dpy:
        lib.eglMakeCurrent(dpy, None, None, None)


def create_headless_context() -> moderngl.Context:
    """An OpenGL 3.3+ context with no window (EGL; Mesa llvmpipe when there is no GPU)."""
    try:
        return moderngl.create_standalone_context(require=330, backend="egl")
    except Exception as exc:  # moderngl raises plain Exception subclasses per backend
        raise UserError(
            f"cannot create a headless OpenGL context through EGL ({exc}); install Mesa's EGL "
            "(apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri)"
        ) from None


class RenderTarget:
    """A framebuffer to draw into (multisampled when ``samples`` > 1) and, if multisampled,
    the single-sample one it resolves into, which is what :meth:`read` returns."""

    def __init__(self, ctx: moderngl.Context, size: tuple[int, int], samples: int = 0) -> None:
        self.ctx = ctx
        self.size = (int(size[0]), int(size[1]))
        self.samples = min(samples, ctx.max_samples) if samples > 1 else 0
        self.fbo = ctx.framebuffer(ctx.renderbuffer(self.size, 4, samples=self.samples),
                                   ctx.depth_renderbuffer(self.size, samples=self.samples))
        self.resolved = (ctx.framebuffer(ctx.renderbuffer(self.size, 4)) if self.samples
                         else self.fbo)

    def resolve(self) -> None:
        if self.samples:
            self.ctx.copy_framebuffer(self.resolved, self.fbo)

    def read(self) -> np.ndarray:
        """The resolved frame as (H, W, 3) uint8 RGB, top row first."""
        w, h = self.size
        raw = self.resolved.read(components=3, alignment=1)
        return np.frombuffer(raw, np.uint8).reshape(h, w, 3)[::-1]

    def read_depth(self) -> np.ndarray:
        """Window-space depth (H, W) float32 in [0, 1], top row first; 1 where nothing was
        drawn. Single-sample targets only (what the picking and the tests read)."""
        if self.samples:
            raise ValueError("depth can only be read from a single-sample target")
        w, h = self.size
        raw = self.fbo.read(components=1, attachment=-1, dtype="f4")
        return np.frombuffer(raw, np.float32).reshape(h, w)[::-1]

    def release(self) -> None:
        for fb in {self.fbo, self.resolved}:
            for att in (*fb.color_attachments, fb.depth_attachment):
                if att is not None:
                    att.release()
            fb.release()


class Offscreen:
    """A renderer with its own headless context and framebuffer; ``render`` returns pixels.
    Its context is current only inside its own calls, so several of these and a window can
    live in one thread."""

    def __init__(self, size: tuple[int, int] = (1280, 720), samples: int = 4,
                 ctx: moderngl.Context | None = None) -> None:
        self.ctx = ctx or create_headless_context()
        try:
            self.size = (int(size[0]), int(size[1]))
            self.target = RenderTarget(self.ctx, self.size, samples)
            self.samples = self.target.samples
            self.renderer = Renderer(self.ctx, self.size)
            self.gl_renderer = str(self.ctx.info["GL_RENDERER"])
        finally:
            release_egl_current()

    @contextlib.contextmanager
    def current(self) -> Iterator[moderngl.Context]:
        """Make this context current for the block (then none)."""
        self.ctx.__enter__()
        try:
            yield self.ctx
        finally:
            release_egl_current()

    def draw(self, scene: Scene, camera: Camera) -> None:
        """Render without reading back (for timing); ``finish`` waits for the GL."""
        with self.current():
            self.renderer.draw(scene, camera, self.target.fbo)
            self.target.resolve()

    def finish(self) -> None:
        with self.current():
            self.ctx.finish()

    def render(self, scene: Scene, camera: Camera) -> np.ndarray:
        """The frame as (H, W, 3) uint8 RGB, top row first."""
        with self.current():
            self.renderer.draw(scene, camera, self.target.fbo)
            self.target.resolve()
            image = self.target.read().copy()
            self.renderer.check_error()
        return image

    def read_depth(self) -> np.ndarray:
        """The last frame's depth (see :meth:`RenderTarget.read_depth`)."""
        with self.current():
            return self.target.read_depth().copy()

    @property
    def error(self) -> str:
        """OpenGL's error flag (``GL_NO_ERROR`` when all went well)."""
        with self.current():
            return self.ctx.error

    def release(self) -> None:
        with self.current():
            self.ctx.release()

    def __enter__(self) -> Offscreen:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def save_png(path: str | Path, image: np.ndarray) -> None:
    from PIL import Image

    Image.fromarray(np.ascontiguousarray(image)).save(path)


class VideoWriter:
    """MP4 (H.264, yuv420p) through the ffmpeg binary that imageio-ffmpeg ships.

    Written to a partial sibling (common.paths) and renamed on :meth:`close`, so a failed
    render never leaves a broken video nor replaces a good one; :meth:`abort` discards it.
    An output ffmpeg cannot write is one line (:class:`UserError`), never a broken pipe.
    """

    def __init__(self, path: str | Path, size: tuple[int, int], fps: float,
                 quality: int = 20) -> None:
        import imageio_ffmpeg

        w, h = size
        if w % 2 or h % 2:
            raise UserError(f"video size {w}x{h}: width and height must be even for H.264")
        self.path = Path(path)
        if not self.path.parent.is_dir():
            raise UserError(f"{self.path}: folder {self.path.parent} does not exist")
        if self.path.is_dir():
            raise UserError(f"{self.path}: is a folder; give a video file name")
        self.frames = 0
        self._tmp = partial_path(self.path)
        try:  # can it be written at all? (ffmpeg would only fail on the first frame)
            self._tmp.open("wb").close()
        except OSError as exc:
            raise cannot_write(self.path, exc) from None
        self._gen = imageio_ffmpeg.write_frames(
            str(self._tmp), (w, h), fps=fps, codec="libx264", pix_fmt_out="yuv420p",
            quality=None, output_params=["-crf", str(quality), "-preset", "veryfast"],
            macro_block_size=1, ffmpeg_log_level="error",
        )
        self._gen.send(None)

    def write(self, frame: np.ndarray) -> None:
        try:
            self._gen.send(np.ascontiguousarray(frame))
        except (OSError, RuntimeError, StopIteration) as exc:
            self.abort()
            raise self._failed(exc) from None
        self.frames += 1

    def _failed(self, exc: BaseException) -> UserError:
        first = next((ln for ln in str(exc).splitlines() if ln.strip()), type(exc).__name__)
        return UserError(f"{self.path}: ffmpeg could not write the video ({first.strip()}); "
                         "nothing was written there")

    def close(self) -> None:
        """Finish the video and move it into place."""
        if self._gen is None:
            return
        gen, self._gen = self._gen, None
        try:
            gen.close()
        except (OSError, RuntimeError) as exc:
            discard(self._tmp)
            raise self._failed(exc) from None
        finish_partial(self._tmp, self.path)

    def abort(self) -> None:
        """Stop ffmpeg and discard the partial video."""
        gen, self._gen = self._gen, None
        if gen is not None:
            with contextlib.suppress(Exception):
                gen.close()
        discard(self._tmp)

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def probe_video(path: str | Path) -> dict:
    """Frame count, size and fps of a video file, as ffmpeg reads it back."""
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    frames = sum(1 for _ in reader)
    reader.close()
    return {"frames": frames, "size": tuple(meta["size"]), "fps": meta["fps"]}


def parse_size(text: str) -> tuple[int, int]:
    """``1280x720`` -> (1280, 720); a UserError names the bad option value."""
    w, sep, h = str(text).lower().partition("x")
    try:
        size = (int(w), int(h))
    except ValueError:
        size = (0, 0)
    if not sep or not (16 <= size[0] <= 8192 and 16 <= size[1] <= 8192):
        raise UserError(f"--size {text!r}: expected WIDTHxHEIGHT, each 16..8192, e.g. 1280x720")
    return size
