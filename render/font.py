"""A bitmap-font atlas for the HUD, rasterised once in code from Pillow's built-in font.

Pillow ships its font inside the wheel (FreeType-rendered when FreeType is present), so the HUD
needs no font file on disk. Glyphs are laid out in a grid; text becomes one textured quad per
glyph, drawn instanced.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from PIL import Image, ImageDraw, ImageFont

FIRST, LAST = 32, 126  # printable ASCII; anything else is drawn as '?'


@dataclass(frozen=True)
class FontAtlas:
    """``image`` (H, W) uint8 coverage; per glyph: ``uv`` (n, 4) u0 v0 u1 v1 in texels,
    ``advance`` (n,) in pixels; every glyph cell is ``cell_w x line_height``; ``white`` is
    a texel rectangle of full coverage, for solid panels drawn with the same program."""

    image: np.ndarray
    uv: np.ndarray
    advance: np.ndarray
    cell_w: int
    line_height: int
    white: tuple[float, float, float, float]

    def layout(self, text: str, x: float, y: float, scale: float = 1.0) -> np.ndarray:
        """Screen quads (n, 8): x0 y0 x1 y1 u0 v0 u1 v1 for the glyphs of one or more lines
        starting at (x, y), top-left origin; spaces take room but no quad."""
        quads = []
        pen_x, pen_y = x, y
        for ch in text:
            if ch == "\n":
                pen_x, pen_y = x, pen_y + self.line_height * scale
                continue
            code = ord(ch)
            g = (code if FIRST <= code <= LAST else ord("?")) - FIRST
            if ch != " ":
                quads.append([pen_x, pen_y, pen_x + self.cell_w * scale,
                              pen_y + self.line_height * scale, *self.uv[g]])
            pen_x += self.advance[g] * scale
        return np.asarray(quads, np.float32).reshape(-1, 8)

    def measure(self, text: str, scale: float = 1.0) -> tuple[float, float]:
        """Width and height in pixels of the laid-out text."""
        lines = text.split("\n")
        width = 0.0
        for line in lines:
            codes = [(ord(c) if FIRST <= ord(c) <= LAST else ord("?")) - FIRST for c in line]
            width = max(width, float(self.advance[codes].sum()) if codes else 0.0)
        return width * scale, len(lines) * self.line_height * scale


def build_atlas(size: int = 15) -> FontAtlas:
    """Rasterise printable ASCII at ``size`` pixels into a 16-column grid."""
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:  # Pillow without FreeType: the fixed bitmap font
        font = ImageFont.load_default()
    ascent, descent = font.getmetrics() if hasattr(font, "getmetrics") else (size, size // 4)
    chars = [chr(c) for c in range(FIRST, LAST + 1)]
    advance = np.array([font.getlength(c) for c in chars], np.float32)
    advance[0] = max(advance[0], 0.33 * size)  # the built-in font's space is too tight for a HUD
    cell_w = int(np.ceil(max(font.getbbox(c)[2] for c in chars))) + 2
    line_h = ascent + descent + 2
    cols = 16
    rows = len(chars) // cols + 1  # one spare cell at least, filled solid for panels
    img = Image.new("L", (cols * cell_w, rows * line_h), 0)
    draw = ImageDraw.Draw(img)
    uv = np.zeros((len(chars), 4), np.float32)
    for i, c in enumerate(chars):
        cx, cy = (i % cols) * cell_w, (i // cols) * line_h
        draw.text((cx + 1, cy + 1), c, font=font, fill=255)
        uv[i] = (cx, cy, cx + cell_w, cy + line_h)
    wx, wy = (len(chars) % cols) * cell_w, (len(chars) // cols) * line_h
    draw.rectangle((wx, wy, wx + 3, wy + 3), fill=255)
    white = (wx + 1.0, wy + 1.0, wx + 2.0, wy + 2.0)
    return FontAtlas(np.asarray(img), uv, advance, cell_w, line_h, white)
