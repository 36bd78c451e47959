"""Fast text for the animation's changing numbers: monospace glyph sprites rendered once by
matplotlib and composited into the frame buffer with numpy.
"""
from __future__ import annotations

import math

import numpy as np

MONO = "DejaVu Sans Mono"


class _SpriteFont:
    """Glyphs of one monospace font, rendered once by matplotlib's Agg text path, pasted with numpy.

    Drawing a changing string through matplotlib lays it out and renders each
    glyph through FreeType on every draw (its cost: docs/studies.md); the
    animation's numbers change every frame.  Here every character is rendered once (on a sprite sheet,
    each at a known baseline point), cropped, and composited at its pen
    position: the same pixels as matplotlib's for a monospace font (to the
    rounding of the pen position to whole pixels).
    """

    def __init__(self, size_pt: float, dpi: float, weight: str = "normal"):
        from matplotlib.backends.backend_agg import RendererAgg
        from matplotlib.font_manager import FontProperties

        self.prop = FontProperties(family=MONO, size=size_pt, weight=weight)
        self.dpi = dpi
        probe = RendererAgg(8, 8, dpi)
        w20, _, _ = probe.get_text_width_height_descent("0" * 20, self.prop, ismath=False)
        _, h, d = probe.get_text_width_height_descent("lp", self.prop, ismath=False)
        self.advance = w20 / 20.0
        self.ascent, self.descent = h - d, d  # of "lp", as matplotlib lays out lines
        self.line = 1.2 * h  # matplotlib's default linespacing
        self.glyphs: dict[str, tuple[np.ndarray, int, int]] = {" ": (np.zeros((0, 0), np.float32), 0, 0)}
        self._masks: dict[tuple, tuple[np.ndarray, int, int]] = {}
        self._add("0123456789.,:;+-−=()/%|°²→·Δ abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ_")

    def _add(self, chars: str) -> None:
        from matplotlib.backends.backend_agg import RendererAgg

        chars = "".join(sorted({c for c in chars if c not in self.glyphs}))
        if not chars:
            return
        adv = self.advance
        x0 = int(math.ceil(2 * adv))
        base = int(math.ceil(2 * (self.ascent + self.descent))) + 4
        W = int(math.ceil(x0 + 2 * adv * len(chars) + 3 * adv))
        H = 2 * base
        r = RendererAgg(W, H, self.dpi)
        gc = r.new_gc()
        gc.set_foreground("white")
        r.draw_text(gc, x0, base, " ".join(chars), self.prop, 0.0)  # (x, y): baseline-left, y downwards
        gc.restore()
        alpha = np.asarray(r.buffer_rgba())[:, :, 3].astype(np.float32) / 255.0
        for i, ch in enumerate(chars):
            ax_ = x0 + 2 * i * adv
            c0, c1 = int(math.floor(ax_ - 0.5 * adv)), int(math.ceil(ax_ + 1.5 * adv))
            cell = alpha[:, c0:c1]
            rows = np.flatnonzero(cell.max(axis=1) > 0)
            cols = np.flatnonzero(cell.max(axis=0) > 0)
            if rows.size == 0:
                self.glyphs[ch] = (np.zeros((0, 0), np.float32), 0, 0)
                continue
            m = cell[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1].copy()
            self.glyphs[ch] = (m, c0 + int(cols[0]) - int(round(ax_)), int(rows[0]) - base)

    def width(self, s: str) -> float:
        return max((len(line) for line in s.split("\n")), default=0) * self.advance

    def mask(self, s: str, ha: str = "left", va: str = "baseline") -> tuple[np.ndarray, int, int]:
        """Coverage (h, w) of ``s`` and the (column, row) of its top-left relative to the anchor point."""
        key = (s, ha, va)
        hit = self._masks.get(key)
        if hit is not None:
            return hit
        self._add(s.replace("\n", ""))
        lines = s.split("\n")
        block = self.ascent + self.descent + (len(lines) - 1) * self.line
        top = {"top": 0.0, "center": -0.5 * block, "bottom": -block, "baseline": -self.ascent}[va]
        pieces = []
        for k, line in enumerate(lines):
            w = len(line) * self.advance
            x_left = {"left": 0.0, "center": -0.5 * w, "right": -w}[ha]
            baseline = int(round(top + self.ascent + k * self.line))
            for i, ch in enumerate(line):
                m, dx, dy = self.glyphs[ch]
                if m.size:
                    pieces.append((m, int(round(x_left + i * self.advance)) + dx, baseline + dy))
        if not pieces:
            hit = (np.zeros((0, 0), np.float32), 0, 0)
        else:
            c0 = min(p[1] for p in pieces)
            r0 = min(p[2] for p in pieces)
            c1 = max(p[1] + p[0].shape[1] for p in pieces)
            r1 = max(p[2] + p[0].shape[0] for p in pieces)
            M = np.zeros((r1 - r0, c1 - c0), np.float32)
            for m, c, r in pieces:
                sub = M[r - r0:r - r0 + m.shape[0], c - c0:c - c0 + m.shape[1]]
                np.maximum(sub, m, out=sub)
            hit = (M[:, :, None], c0, r0)
        if len(self._masks) > 4096:
            self._masks.clear()
        self._masks[key] = hit
        return hit

    def draw(self, buf: np.ndarray, s: str, x: float, y: float, colour, ha: str = "left", va: str = "baseline") -> None:
        """Composite ``s`` into ``buf`` (h, w, 4 uint8) at pixel (x right, y down) with the given alignment."""
        if not s:
            return
        M, dc, dr = self.mask(s, ha, va)
        if M.size == 0:
            return
        c0, r0 = int(round(x)) + dc, int(round(y)) + dr
        r1, c1 = r0 + M.shape[0], c0 + M.shape[1]
        Hb, Wb = buf.shape[:2]
        if r0 < 0 or c0 < 0 or r1 > Hb or c1 > Wb:  # clip at the canvas edge
            rr0, cc0, rr1, cc1 = max(r0, 0), max(c0, 0), min(r1, Hb), min(c1, Wb)
            if rr0 >= rr1 or cc0 >= cc1:
                return
            M = M[rr0 - r0:rr1 - r0, cc0 - c0:cc1 - c0]
            r0, r1, c0, c1 = rr0, rr1, cc0, cc1
        reg = buf[r0:r1, c0:c1, :3]
        rgb = np.asarray(colour, np.float32)[:3] * 255.0
        reg[...] = (reg + (rgb - reg) * M + 0.5).astype(np.uint8)


class _TextSlot:
    """A dynamic text at a fixed place: a string and colour set per frame, drawn with a :class:`_SpriteFont`."""

    def __init__(self, font: _SpriteFont, x: float, y: float, ha: str = "left", va: str = "baseline",
                 colour="#222222"):
        from matplotlib.colors import to_rgb

        self.font, self.x, self.y, self.ha, self.va = font, x, y, ha, va
        self._to_rgb = to_rgb
        self.text, self.colour = "", to_rgb(colour)

    def set(self, text: str, colour=None) -> None:
        self.text = text
        if colour is not None:
            self.colour = self._to_rgb(colour)

    def draw(self, buf: np.ndarray) -> None:
        self.font.draw(buf, self.text, self.x, self.y, self.colour, self.ha, self.va)

