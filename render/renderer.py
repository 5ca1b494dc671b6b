"""The moderngl scene renderer, independent of where its pixels go (a window or an FBO).

Per frame: (1) the floor; (2) soft shadows, one floor quad per caster redrawing the floor
darker (MIN blend); (3) three instanced draws (capsule, box, arrow meshes); (4) the sky where
nothing else was drawn; (5) the HUD in pixel space.
Instance buffers grow as needed and are re-filled each frame, so the cost of a frame is one
upload and a handful of draw calls whatever the number of characters.
"""

from __future__ import annotations

import math

import moderngl
import numpy as np

from common.errors import UserError
from render import meshes, shaders
from render.camera import Camera
from render.font import FontAtlas, build_atlas
from render.scene import Scene

LIGHT = np.array([-0.45, 1.0, 0.55]) / np.linalg.norm([-0.45, 1.0, 0.55])  # toward the key light
FOG = 0.006  # per metre, beyond the first 25 m (shaders.py)
FLOOR_HALF_SIZE = 700.0
PANEL_RGBA = (0.05, 0.06, 0.08, 0.55)  # the translucent panel behind HUD text
# Capsule meshes by on-screen thickness: (segments, rings per half, minimum radius in px).
CAPSULE_LODS = ((16, 6, 9.0), (10, 3, 2.5), (4, 1, 0.0))

_SHAPE_ATTRS = ("i_r0", "i_r1", "i_r2", "i_pos", "i_scale", "i_params", "i_color")
_SHAPE_FMT = "3f 3f 3f 3f 3f 2f 4f/i"


def _mat(m: np.ndarray) -> bytes:
    """Row-major numpy matrix to the column-major bytes GLSL expects."""
    return np.ascontiguousarray(m.T, dtype=np.float32).tobytes()


class _Instanced:
    """One mesh drawn instanced from a growable per-instance buffer."""

    def __init__(self, ctx: moderngl.Context, prog: moderngl.Program, mesh: meshes.Mesh | None,
                 per_vertex: tuple[str, ...], instance_fmt: str, instance_attrs: tuple[str, ...],
                 strip: np.ndarray | None = None) -> None:
        self.ctx, self.prog = ctx, prog
        self.instance_fmt, self.instance_attrs = instance_fmt, instance_attrs
        if mesh is not None:
            verts, idx = mesh
            self.vbo = ctx.buffer(verts.tobytes())
            self.ibo: moderngl.Buffer | None = ctx.buffer(idx.tobytes())
            self.vertex_fmt, self.mode = "3f 3f 1f", moderngl.TRIANGLES
        else:
            self.vbo = ctx.buffer(np.asarray(strip, np.float32).tobytes())
            self.ibo, self.vertex_fmt, self.mode = None, "2f", moderngl.TRIANGLE_STRIP
        self.per_vertex = per_vertex
        self.capacity = 0
        self.inst: moderngl.Buffer | None = None
        self.vao: moderngl.VertexArray | None = None

    def _ensure(self, nbytes: int) -> None:
        if nbytes <= self.capacity and self.vao is not None:
            return
        self.capacity = max(nbytes, 2 * self.capacity, 4096)
        if self.inst is not None:
            self.vao.release()
            self.inst.release()
        self.inst = self.ctx.buffer(reserve=self.capacity, dynamic=True)
        content = [(self.vbo, self.vertex_fmt, *self.per_vertex),
                   (self.inst, self.instance_fmt, *self.instance_attrs)]
        self.vao = self.ctx.vertex_array(self.prog, content, index_buffer=self.ibo)

    def draw(self, data: np.ndarray) -> None:
        if len(data) == 0:
            return
        raw = np.ascontiguousarray(data, np.float32).tobytes()
        self._ensure(len(raw))
        self.inst.write(raw)
        self.vao.render(self.mode, instances=len(data))


class Renderer:
    """Draws a :class:`Scene` seen by a :class:`Camera` into a framebuffer of ``size``."""

    def __init__(self, ctx: moderngl.Context, size: tuple[int, int]) -> None:
        if ctx.version_code < 330:
            raise UserError(f"OpenGL 3.3 is needed; this context offers {ctx.version_code}")
        self.ctx = ctx
        p = ctx.program
        self.shape_prog = p(vertex_shader=shaders.SHAPE_VS, fragment_shader=shaders.SHAPE_FS)
        self.floor_prog = p(vertex_shader=shaders.FLOOR_VS, fragment_shader=shaders.FLOOR_FS)
        self.sky_prog = p(vertex_shader=shaders.SKY_VS, fragment_shader=shaders.SKY_FS)
        self.shadow_prog = p(vertex_shader=shaders.SHADOW_VS, fragment_shader=shaders.SHADOW_FS)
        self.hud_prog = p(vertex_shader=shaders.HUD_VS, fragment_shader=shaders.HUD_FS)
        per_vertex = ("in_pos", "in_normal", "in_side")

        def shape(mesh: meshes.Mesh) -> _Instanced:
            return _Instanced(ctx, self.shape_prog, mesh, per_vertex, _SHAPE_FMT, _SHAPE_ATTRS)

        self.capsule_lods = [(shape(meshes.capsule(seg, rings)), px)
                             for seg, rings, px in CAPSULE_LODS]
        self.box = shape(meshes.box())
        self.arrow = shape(meshes.arrow())
        self.shadows = _Instanced(ctx, self.shadow_prog, None, ("in_corner",), "3f 3f 1f/i",
                                  ("i_a", "i_b", "i_radius"), strip=meshes.quad())
        self.glyphs = _Instanced(ctx, self.hud_prog, None, ("in_corner",), "4f 4f 4f/i",
                                 ("i_rect", "i_uv", "i_color"), strip=meshes.quad())
        fv, fi = meshes.floor_grid(FLOOR_HALF_SIZE, 60)
        self.floor_vao = ctx.vertex_array(
            self.floor_prog, [(ctx.buffer(fv.tobytes()), "2f", "in_xz")],
            index_buffer=ctx.buffer(fi.tobytes()))
        self.sky_vao = ctx.vertex_array(self.sky_prog, [])
        self.atlas: FontAtlas | None = None
        self.atlas_tex: moderngl.Texture | None = None
        self._font_px = 0
        self.hud_visible = True
        self.size = (0, 0)
        self.resize(size)

    def resize(self, size: tuple[int, int]) -> None:
        """Adopt a new framebuffer size; the HUD font follows the height."""
        if tuple(size) == self.size:
            return
        self.size = (int(size[0]), int(size[1]))
        font_px = max(11, round(self.size[1] / 48))
        if font_px != self._font_px:
            self._font_px = font_px
            self.atlas = build_atlas(font_px)
            if self.atlas_tex is not None:
                self.atlas_tex.release()
            img = np.ascontiguousarray(self.atlas.image)
            self.atlas_tex = self.ctx.texture((img.shape[1], img.shape[0]), 1, img.tobytes())
            self.atlas_tex.filter = (moderngl.NEAREST, moderngl.NEAREST)

    def draw(self, scene: Scene, camera: Camera, fbo: moderngl.Framebuffer) -> None:
        """Render ``scene`` into ``fbo`` (whose size must be ``self.size``)."""
        ctx = self.ctx
        w, h = self.size
        vp = camera.view_projection(w, h)
        light = LIGHT.astype(np.float32).tobytes()

        # 1. floor, centred under the camera's target in whole floor cells
        fbo.use()
        ctx.viewport = (0, 0, w, h)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.CULL_FACE)
        fbo.clear(0.0, 0.0, 0.0, 1.0, depth=1.0)
        eye = camera.eye.astype(np.float32).tobytes()
        cell = 2 * FLOOR_HALF_SIZE / 60
        origin = np.round(np.asarray(camera.target, float)[[0, 2]] / cell) * cell
        f = self.floor_prog
        f["u_viewproj"].write(_mat(vp))
        f["u_eye"].write(eye)
        f["u_origin"].value = tuple(float(v) for v in origin)
        f["u_fog"].value = FOG
        self.floor_vao.render(moderngl.TRIANGLES)

        # 2. soft shadows: the floor redrawn darker under each caster, keeping the darkest
        ctx.disable(moderngl.DEPTH_TEST)
        ctx.enable(moderngl.BLEND)
        ctx.blend_equation = moderngl.MIN
        sp = self.shadow_prog
        sp["u_viewproj"].write(_mat(vp))
        sp["u_light"].write(light)
        sp["u_eye"].write(eye)
        sp["u_fog"].value = FOG
        self.shadows.draw(scene.casters())
        ctx.blend_equation = moderngl.FUNC_ADD
        ctx.disable(moderngl.BLEND)
        ctx.enable(moderngl.DEPTH_TEST)

        # 3. shapes
        s = self.shape_prog
        s["u_viewproj"].write(_mat(vp))
        s["u_eye"].write(eye)
        s["u_light"].write(light)
        s["u_fog"].value = FOG
        ctx.enable(moderngl.CULL_FACE)
        size_px = self._screen_thickness(scene.capsules, camera)
        drawn = size_px >= 0
        for mesh, min_px in self.capsule_lods:
            pick = drawn & (size_px >= min_px)
            mesh.draw(scene.capsules[pick])
            drawn &= ~pick
        self.box.draw(scene.boxes)
        ctx.disable(moderngl.CULL_FACE)

        # 4. sky, only where nothing was drawn (depth still at the far plane)
        ctx.depth_func = "<="
        self.sky_prog["u_inv_viewproj"].write(_mat(np.linalg.inv(vp)))
        self.sky_prog["u_eye"].write(eye)
        self.sky_vao.render(moderngl.TRIANGLES, vertices=3)
        ctx.depth_func = "<"

        # 5. on top of everything (a push from behind stays visible): the physics overlay's
        # translucent bodies, arrows, then the markers, blended by their alpha (held arrows
        # fade out)
        ctx.disable(moderngl.DEPTH_TEST)
        ctx.enable(moderngl.CULL_FACE)
        ctx.enable(moderngl.BLEND)
        ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
        self.capsule_lods[0][0].draw(scene.overlay)
        self.arrow.draw(scene.arrows)
        self.capsule_lods[0][0].draw(scene.on_top)
        ctx.disable(moderngl.BLEND)
        ctx.disable(moderngl.CULL_FACE)
        ctx.enable(moderngl.DEPTH_TEST)

        # 6. HUD
        if self.hud_visible and scene.hud:
            ctx.disable(moderngl.DEPTH_TEST)
            ctx.enable(moderngl.BLEND)
            ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
            self.hud_prog["u_viewport"].value = (float(w), float(h))
            self.atlas_tex.use(0)
            self.hud_prog["u_atlas"].value = 0
            self.glyphs.draw(self._hud_quads(scene.hud))
            ctx.disable(moderngl.BLEND)

    def _screen_thickness(self, rows: np.ndarray, camera: Camera) -> np.ndarray:
        """Approximate on-screen radius in pixels of each instance's cross-section (what its
        tessellation around must resolve); -1 for instances wholly outside the view (frustum
        culling of the bounding sphere, on the CPU, vectorised)."""
        if len(rows) == 0:
            return np.zeros(0)
        w, h = self.size
        view = camera.view()
        c = rows[:, 9:12] @ view[:3, :3].T + view[:3, 3]
        thick = rows[:, 15] * rows[:, 12:15].max(axis=1)
        radius = thick + rows[:, 16] * rows[:, 13]
        depth = -c[:, 2]
        ty = math.tan(camera.fov_y / 2)
        tx = ty * w / h
        visible = ((depth > camera.near - radius)
                   & (np.abs(c[:, 0]) <= depth * tx + radius * math.sqrt(1 + tx * tx))
                   & (np.abs(c[:, 1]) <= depth * ty + radius * math.sqrt(1 + ty * ty)))
        px = thick / np.maximum(depth, 1e-3) * (h / 2) / ty
        return np.where(visible, px, -1.0)

    def _hud_quads(self, blocks: list[tuple[str, str]]) -> np.ndarray:
        """Glyph quads (with a translucent panel behind each block) for the HUD blocks."""
        atlas = self.atlas
        w, h = self.size
        pad = max(4, atlas.line_height // 3)
        rows = []
        for anchor, text in blocks:
            tw, th = atlas.measure(text)
            x = pad * 2 if "left" in anchor else w - tw - pad * 2
            y = pad * 2 if "top" in anchor else h - th - pad * 2
            if anchor == "center":
                x, y = (w - tw) / 2, (h - th) / 2
            panel = [x - pad, y - pad, x + tw + pad, y + th + pad, *atlas.white, *PANEL_RGBA]
            rows.append(np.asarray([panel], np.float32))
            quads = atlas.layout(text, math.floor(x), math.floor(y))
            color = np.tile(np.float32([0.95, 0.96, 0.98, 1.0]), (len(quads), 1))
            rows.append(np.concatenate([quads, color], axis=1))
        return np.concatenate(rows) if rows else np.zeros((0, 12), np.float32)

    def check_error(self) -> None:
        """Raise if OpenGL recorded an error since the last check."""
        err = self.ctx.error
        if err != "GL_NO_ERROR":
            raise RuntimeError(f"OpenGL error: {err}")

