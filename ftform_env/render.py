"""Small, fast, deterministic software rasteriser for formation frames.

:func:`render_formation` draws a whole frame (uint8 RGB, (H, W, 3)) from
follower positions, headings, the virtual leader, desired slots, the
communication graph and trails; :class:`Canvas` is the drawing surface it
uses; :func:`show_human` puts frames in a window; :func:`save_png` writes
them with no imaging library.

Everything here depends on numpy only (plus the standard library's ``zlib``
and ``struct`` for :func:`save_png`).  :func:`show_human` imports matplotlib
or pygame lazily, the first time it is called.

Coordinate conventions
----------------------
World coordinates are metres with ``y`` pointing *up*.  A :class:`Canvas`
maps the rectangle ``bounds = (xmin, xmax, ymin, ymax)`` onto an image of
``height x width`` pixels; the shorter side of the rectangle is padded
(symmetrically) so that one metre has the same number of pixels along both
axes.  The continuous pixel coordinates of a world point are::

    u = (x - xmin) * scale          # column, grows to the right
    v = (ymax - y) * scale          # row, grows downwards

and pixel ``(row, col)`` covers ``[col, col + 1) x [row, row + 1)``, so the
pixel containing a point is ``(floor(v), floor(u))``
(:meth:`Canvas.world_to_pixel`).

All drawing is vectorised with numpy (fancy indexing on the image): each
primitive is rasterised by sampling points along segments or by testing the
pixel centres of a small bounding box, never with per-pixel Python loops.
The batched methods (:meth:`Canvas.segments`, :meth:`Canvas.disks`,
:meth:`Canvas.arrows`, :meth:`Canvas.crosses`, :meth:`Canvas.triangles`)
draw many shapes in one call; the singular methods are thin wrappers.
Calls paint in call order; where shapes of one batch overlap, which one ends
on top is fixed (deterministic) but unspecified.  Every primitive
clips at the image border (nothing wraps around) and silently skips
non-finite coordinates.

Colours are RGB triples: ints in 0..255, floats in 0..1 (a float triple whose
largest component is <= 1 is scaled by 255) or ``"#rrggbb"`` strings.
"""

from __future__ import annotations

import math
import os
import struct
import sys
import zlib
from typing import Any, Iterable, Sequence

import numpy as np

__all__ = [
    "Canvas",
    "render_formation",
    "formation_bounds",
    "follower_color",
    "trail_color",
    "show_human",
    "close_human",
    "save_png",
    "FOLLOWER_PALETTE",
    "BACKGROUND",
    "GRID_COLOR",
    "AXIS_COLOR",
    "EDGE_COLOR",
    "PIN_EDGE_COLOR",
    "HEADING_COLOR",
    "LEADER_COLOR",
    "OUTLINE_COLOR",
]

# --------------------------------------------------------------------------
# Colours
# --------------------------------------------------------------------------

#: Fixed per-follower palette (tab10 without grey, then darker variants);
#: follower ``i`` gets ``FOLLOWER_PALETTE[i % len(FOLLOWER_PALETTE)]``.
FOLLOWER_PALETTE = np.array(
    [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (188, 189, 34),
        (23, 190, 207),
        (17, 70, 110),
        (170, 80, 0),
        (20, 95, 20),
        (140, 20, 25),
        (95, 60, 130),
        (90, 55, 45),
        (160, 60, 130),
        (115, 115, 15),
        (10, 120, 135),
    ],
    dtype=np.uint8,
)
FOLLOWER_PALETTE.setflags(write=False)

BACKGROUND = (255, 255, 255)
GRID_COLOR = (232, 232, 232)
AXIS_COLOR = (200, 200, 200)
EDGE_COLOR = (150, 150, 150)  # follower -> follower arrows
PIN_EDGE_COLOR = (70, 70, 70)  # leader -> pinned follower arrows (dashed)
HEADING_COLOR = (25, 25, 25)
OUTLINE_COLOR = (40, 40, 40)
LEADER_COLOR = (0, 0, 0)
LEADER_TRAIL_COLOR = (0, 0, 0)

_TRAIL_WHITE_BLEND = 0.35  # trails are the follower colour blended toward white


def follower_color(i: int) -> tuple[int, int, int]:
    """Disk / slot colour of follower ``i`` (palette cycles)."""
    c = FOLLOWER_PALETTE[int(i) % len(FOLLOWER_PALETTE)]
    return (int(c[0]), int(c[1]), int(c[2]))


def _trail_palette() -> np.ndarray:
    p = FOLLOWER_PALETTE.astype(np.float64)
    out = np.rint(p + (255.0 - p) * _TRAIL_WHITE_BLEND).astype(np.uint8)
    out.setflags(write=False)
    return out


_TRAIL_PALETTE = _trail_palette()


def trail_color(i: int) -> tuple[int, int, int]:
    """Trail colour of follower ``i`` (its colour, lightened a little)."""
    c = _TRAIL_PALETTE[int(i) % len(_TRAIL_PALETTE)]
    return (int(c[0]), int(c[1]), int(c[2]))


def _as_color(color: Any) -> np.ndarray:
    """One colour -> uint8 array of shape (3,)."""
    if isinstance(color, str):
        s = color.strip().lstrip("#")
        if len(s) == 3:
            s = "".join(ch * 2 for ch in s)
        if len(s) != 6:
            raise ValueError(f"cannot parse colour {color!r}")
        return np.array([int(s[k : k + 2], 16) for k in (0, 2, 4)], dtype=np.uint8)
    c = np.asarray(color)
    if c.shape == (4,):  # ignore an alpha channel
        c = c[:3]
    if c.shape != (3,):
        raise ValueError(f"a colour must be an RGB triple, got shape {c.shape}")
    return _scale_colors(c)


def _scale_colors(c: np.ndarray) -> np.ndarray:
    if c.dtype == np.uint8:
        return c
    if np.issubdtype(c.dtype, np.floating):
        c = np.nan_to_num(c.astype(np.float64), nan=0.0)
        if c.size and c.max() <= 1.0:
            c = c * 255.0
        c = np.rint(c)
    return np.clip(c, 0, 255).astype(np.uint8)


def _as_colors(color: Any, k: int) -> np.ndarray:
    """A single colour or a (k, 3) array of colours -> uint8 (k, 3)."""
    if not isinstance(color, str):
        c = np.asarray(color)
        if c.ndim == 2:
            if c.shape[1] == 4:
                c = c[:, :3]
            if c.shape != (k, 3):
                raise ValueError(f"expected {k} colours of shape ({k}, 3), got {c.shape}")
            return _scale_colors(c)
    return np.broadcast_to(_as_color(color), (k, 3))


def _pack(colors: Any) -> np.ndarray:
    """uint8 (3,) -> 0-d 3-byte void colour; (K, 3) -> (K,) (already packed:
    unchanged).  Packed colours let pixels be written with 1-D indexing."""
    c = np.asarray(colors)
    if c.dtype.kind == "V":
        return c
    c = np.ascontiguousarray(c, dtype=np.uint8)
    if c.ndim == 1:
        return c.view("V3")[0:1].reshape(())
    return c.reshape(-1).view("V3")


# --------------------------------------------------------------------------
# Geometry helpers (pixel space)
# --------------------------------------------------------------------------

_BIG_EXTENT_PX = 48.0  # shapes larger than this are filled one by one


def _clip_segments(
    u0: np.ndarray, v0: np.ndarray, u1: np.ndarray, v1: np.ndarray,
    lo_u: float, hi_u: float, lo_v: float, hi_v: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vectorised Liang-Barsky: parameter range [t0, t1] inside the box."""
    du = u1 - u0
    dv = v1 - v0
    t0 = np.zeros_like(u0)
    t1 = np.ones_like(u0)
    valid = np.ones(u0.shape, dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        for p, q in (
            (-du, u0 - lo_u),
            (du, hi_u - u0),
            (-dv, v0 - lo_v),
            (dv, hi_v - v0),
        ):
            zero = p == 0
            valid &= ~(zero & (q < 0))
            r = q / np.where(zero, 1.0, p)
            neg = p < 0
            pos = p > 0
            t0 = np.where(neg, np.maximum(t0, r), t0)
            t1 = np.where(pos, np.minimum(t1, r), t1)
    valid &= t0 <= t1
    return t0, t1, valid


# --------------------------------------------------------------------------
# Canvas
# --------------------------------------------------------------------------


class Canvas:
    """An RGB uint8 image with a world-metres -> pixels mapping.

    Parameters
    ----------
    height, width:
        Image size in pixels.
    bounds:
        ``(xmin, xmax, ymin, ymax)`` in metres; the shorter side is padded so
        the aspect ratio is kept.  The padded bounds are in :attr:`bounds`.
    background:
        Initial fill colour (white).
    """

    def __init__(
        self,
        height: int = 480,
        width: int = 480,
        bounds: Sequence[float] = (-1.0, 1.0, -1.0, 1.0),
        background: Any = BACKGROUND,
    ) -> None:
        height = int(height)
        width = int(width)
        if height < 1 or width < 1:
            raise ValueError(f"canvas size must be positive, got {height}x{width}")
        b = np.asarray(bounds, dtype=np.float64).reshape(-1)
        if b.shape != (4,) or not np.all(np.isfinite(b)):
            raise ValueError(f"bounds must be 4 finite numbers (xmin, xmax, ymin, ymax), got {bounds!r}")
        xmin, xmax, ymin, ymax = (float(t) for t in b)
        if not (xmax > xmin and ymax > ymin):
            raise ValueError(f"bounds need xmax > xmin and ymax > ymin, got {bounds!r}")
        scale = min(width / (xmax - xmin), height / (ymax - ymin))
        cx, cy = 0.5 * (xmin + xmax), 0.5 * (ymin + ymax)
        hx, hy = 0.5 * width / scale, 0.5 * height / scale
        self.height = height
        self.width = width
        #: pixels per metre (same along both axes)
        self.scale = float(scale)
        #: padded world bounds (xmin, xmax, ymin, ymax)
        self.bounds = (cx - hx, cx + hx, cy - hy, cy + hy)
        self._xmin = cx - hx
        self._ymax = cy + hy
        #: the frame, uint8 (height, width, 3)
        self.image = np.empty((height, width, 3), dtype=np.uint8)
        self.fill(background)

    # -- mapping ----------------------------------------------------------

    def to_px(self, xy: Any) -> tuple[np.ndarray, np.ndarray]:
        """World points (..., 2) -> continuous pixel coords ``(u, v)``."""
        p = np.asarray(xy, dtype=np.float64)
        if p.shape[-1] < 2:
            raise ValueError(f"points need 2 coordinates in the last axis, got shape {p.shape}")
        with np.errstate(over="ignore", invalid="ignore"):
            u = (p[..., 0] - self._xmin) * self.scale
            v = (self._ymax - p[..., 1]) * self.scale
        return u, v

    def world_to_pixel(self, xy: Any) -> tuple[Any, Any]:
        """``(row, col)`` of the pixel containing world point(s) ``xy``.

        May lie outside the image for points outside the bounds.
        """
        u, v = self.to_px(xy)
        r, c = np.floor(v).astype(np.int64), np.floor(u).astype(np.int64)
        if r.ndim == 0:
            return int(r), int(c)
        return r, c

    def pixel_to_world(self, row: Any, col: Any) -> np.ndarray:
        """World coordinates of the centre of pixel ``(row, col)``."""
        row = np.asarray(row, dtype=np.float64)
        col = np.asarray(col, dtype=np.float64)
        x = self._xmin + (col + 0.5) / self.scale
        y = self._ymax - (row + 0.5) / self.scale
        return np.stack([x, y], axis=-1)

    def to_array(self) -> np.ndarray:
        """The frame itself (not a copy)."""
        return self.image

    # -- low-level pixel writers ------------------------------------------

    def _put(self, rows: np.ndarray, cols: np.ndarray, colors: np.ndarray) -> None:
        """Set pixels ``(rows, cols)`` (int64 arrays, same shape) to packed
        colours (:func:`_pack`: one 0-d colour or one per pixel).
        Out-of-image pixels are dropped (never wrapped)."""
        # negative ints become huge as uint64: one comparison per axis
        ok = (rows.view(np.uint64) < self.height) & (cols.view(np.uint64) < self.width)
        flat = rows * self.width + cols
        if not ok.all():
            flat = flat[ok]
            if colors.ndim:
                colors = colors[ok]
        if flat.size:
            # one 3-byte item per pixel: a 1-D fancy assignment is ~3x faster
            # than indexing the (H, W, 3) array with two index arrays
            self.image.reshape(-1).view("V3")[flat] = colors

    def _segments_px(
        self,
        u0: np.ndarray, v0: np.ndarray, u1: np.ndarray, v1: np.ndarray,
        colors: np.ndarray,
        thickness_px: float = 1.0,
        dash_px: float | None = None,
        open_end: bool = False,
    ) -> None:
        """Rasterise K segments given in continuous pixel coordinates.

        Points are sampled at most ``step`` px apart along each axis (1 px
        for thin lines, so consecutive pixels are 8-connected) and stamped
        with a disk of diameter ``thickness_px``.  ``open_end`` leaves out
        each segment's end point (for chained segments, whose next segment
        starts there).  ``colors``: uint8 (3,) / (K, 3) or packed.
        """
        u0, v0, u1, v1 = (np.asarray(a, dtype=np.float64).reshape(-1) for a in (u0, v0, u1, v1))
        k = u0.size
        if k == 0:
            return
        colors = _pack(colors)
        per_seg = colors.ndim == 1
        t = float(thickness_px)
        if not math.isfinite(t) or t <= 0:
            return
        t = min(t, 64.0)
        half = 0.5 * t
        m = half + 2.0
        lo_u, hi_u, lo_v, hi_v = -m, self.width + m, -m, self.height + m
        with np.errstate(invalid="ignore"):
            umin = min(u0.min(), u1.min())
            umax = max(u0.max(), u1.max())
            vmin = min(v0.min(), v1.min())
            vmax = max(v0.max(), v1.max())
        dash = dash_px is not None and dash_px > 0
        if umin >= lo_u and umax <= hi_u and vmin >= lo_v and vmax <= hi_v and not dash:
            # fast path: every endpoint finite and inside the clip box
            cu0, cv0 = u0, v0
            cdu, cdv = u1 - u0, v1 - v0
            ta = tb = None
        else:
            finite = np.isfinite(u0) & np.isfinite(v0) & np.isfinite(u1) & np.isfinite(v1)
            with np.errstate(invalid="ignore", over="ignore"):
                ta, tb, valid = _clip_segments(u0, v0, u1, v1, lo_u, hi_u, lo_v, hi_v)
            valid &= finite
            if not valid.any():
                return
            if not valid.all():
                idx = np.flatnonzero(valid)
                u0, v0, u1, v1, ta, tb = u0[idx], v0[idx], u1[idx], v1[idx], ta[idx], tb[idx]
                if per_seg:
                    colors = colors[idx]
            du = u1 - u0
            dv = v1 - v0
            cu0 = u0 + ta * du
            cv0 = v0 + ta * dv
            cdu = (tb - ta) * du
            cdv = (tb - ta) * dv
            if open_end:  # the end point is only dropped where it was not clipped
                open_end = False
        inv_step = 1.0 if t <= 1.0 else 2.0
        span = np.ceil(np.maximum(np.abs(cdu), np.abs(cdv)) * inv_step).astype(np.int64)
        if open_end:
            n = np.maximum(span, 1)  # samples j / n, j = 0 .. n - 1
            denom = n
        else:
            n = span + 1  # samples j / (n - 1), j = 0 .. n - 1
            denom = np.maximum(span, 1)
        nmax = int(n.max())
        kk = n.size
        total = int(n.sum()) if kk * nmax > 4096 else kk * nmax
        inv = 1.0 / denom
        if kk * nmax <= 2 * total + 4096:
            # dense (K, nmax) sampling; samples past a segment's last one
            # repeat that one
            # (nmax, K) layout: broadcasting along the outer axis keeps the
            # inner loops long and contiguous (much faster than (K, nmax))
            j = np.minimum(np.arange(nmax, dtype=np.float64)[:, None], (n - 1)[None, :])
            frac = j * inv[None, :]
            u = (cu0[None, :] + frac * cdu[None, :]).reshape(-1)
            v = (cv0[None, :] + frac * cdv[None, :]).reshape(-1)
            seg = np.tile(np.arange(kk), nmax) if (per_seg or dash) else None
            frac = frac.reshape(-1)
        else:
            seg = np.repeat(np.arange(kk), n)
            starts = np.cumsum(n) - n
            frac = (np.arange(total) - starts[seg]) * inv[seg]
            u = cu0[seg] + frac * cdu[seg]
            v = cv0[seg] + frac * cdv[seg]
        if dash:
            seg_len = np.hypot(u1 - u0, v1 - v0)
            arc = (ta[seg] + frac * (tb - ta)[seg]) * seg_len[seg]
            keep = (np.floor(arc / float(dash_px)).astype(np.int64) % 2) == 0
            u, v, seg = u[keep], v[keep], seg[keep]
        # floor via an offset cast: coordinates are > -m >= -35 here
        if t <= 1.0:
            rows = (v + 64.0).astype(np.int64) - 64
            cols = (u + 64.0).astype(np.int64) - 64
            self._put(rows, cols, colors[seg] if per_seg else colors)
            return
        r = int(math.ceil(half)) + 1
        off = np.arange(-r, r + 1)
        dy, dx = np.meshgrid(off, off, indexing="ij")
        dy = dy.reshape(-1)
        dx = dx.reshape(-1)
        # a tiny shift breaks ties between pixel centres exactly half the
        # thickness away, so a t-px line is t px wide wherever it lies
        u = u + 1e-6
        v = v + 1e-6
        bu = (u + 64.0).astype(np.int64) - 64
        bv = (v + 64.0).astype(np.int64) - 64
        cols = bu[:, None] + dx[None, :]
        rows = bv[:, None] + dy[None, :]
        d2 = (cols + 0.5 - u[:, None]) ** 2 + (rows + 0.5 - v[:, None]) ** 2
        inside = d2 <= half * half + 1e-9
        sel = np.nonzero(inside)
        self._put(rows[sel], cols[sel], colors[seg[sel[0]]] if per_seg else colors)

    def _fill_regions(
        self,
        cu: np.ndarray, cv: np.ndarray, ext: np.ndarray,
        inside,
        colors: np.ndarray,
    ) -> None:
        """Fill K regions, each within ``ext[k]`` px of ``(cu[k], cv[k])``.

        ``inside(pu, pv, idx)`` gets pixel-centre coordinates of shape
        (len(idx), P) and the region indices ``idx``; returns a bool mask.
        Small regions are filled in one vectorised batch, large ones one by
        one over their bounding box clipped to the image.
        """
        colors = _pack(colors)
        per = colors.ndim == 1
        ok = (
            np.isfinite(cu) & np.isfinite(cv) & np.isfinite(ext) & (ext >= 0)
            & (cu + ext >= 0) & (cu - ext <= self.width)
            & (cv + ext >= 0) & (cv - ext <= self.height)
        )
        small = np.flatnonzero(ok & (ext <= _BIG_EXTENT_PX))
        big = np.flatnonzero(ok & (ext > _BIG_EXTENT_PX))
        if small.size:
            r = int(math.ceil(float(ext[small].max()))) + 1
            off = np.arange(-r, r + 1)
            dy, dx = np.meshgrid(off, off, indexing="ij")
            cols = np.floor(cu[small]).astype(np.int64)[:, None] + dx.reshape(1, -1)
            rows = np.floor(cv[small]).astype(np.int64)[:, None] + dy.reshape(1, -1)
            mask = inside(cols + 0.5, rows + 0.5, small)
            sel = np.nonzero(mask)
            self._put(rows[sel], cols[sel], colors[small[sel[0]]] if per else colors)
        for k in big:
            c0 = max(int(math.floor(cu[k] - ext[k])) - 1, 0)
            c1 = min(int(math.ceil(cu[k] + ext[k])) + 1, self.width)
            r0 = max(int(math.floor(cv[k] - ext[k])) - 1, 0)
            r1 = min(int(math.ceil(cv[k] + ext[k])) + 1, self.height)
            if c0 >= c1 or r0 >= r1:
                continue
            rr, cc = np.mgrid[r0:r1, c0:c1]
            cols = cc.reshape(1, -1)
            rows = rr.reshape(1, -1)
            mask = inside(cols + 0.5, rows + 0.5, np.array([k]))
            sel = np.nonzero(mask[0])[0]
            if sel.size:
                self._put(rows[0, sel], cols[0, sel], colors[k] if per else colors)

    # -- public drawing API ------------------------------------------------

    def fill(self, color: Any) -> "Canvas":
        """Paint the whole image."""
        c = _as_color(color)
        if c[0] == c[1] == c[2]:
            self.image.fill(c[0])
        else:  # copying one packed row per image row is far faster than broadcasting (3,)
            self.image.reshape(self.height, -1)[:] = np.tile(c, self.width)
        return self

    def grid(
        self,
        spacing_m: float = 0.5,
        color: Any = GRID_COLOR,
        axis_color: Any | None = AXIS_COLOR,
        min_px: float = 6.0,
    ) -> "Canvas":
        """1-px grid lines every ``spacing_m`` metres (doubled until the
        lines are at least ``min_px`` apart); the axes x=0 / y=0 in
        ``axis_color`` when visible (None: same as the grid)."""
        sp = float(spacing_m)
        if not math.isfinite(sp) or sp <= 0:
            raise ValueError(f"grid spacing must be positive, got {spacing_m!r}")
        while sp * self.scale < min_px:
            sp *= 2.0
        col = _as_color(color)
        xmin, xmax, ymin, ymax = self.bounds
        xs = np.arange(math.ceil(xmin / sp), math.floor(xmax / sp) + 1) * sp
        ys = np.arange(math.ceil(ymin / sp), math.floor(ymax / sp) + 1) * sp
        cols = np.floor((xs - self._xmin) * self.scale).astype(np.int64)
        rows = np.floor((self._ymax - ys) * self.scale).astype(np.int64)
        cols = cols[(cols >= 0) & (cols < self.width)]
        rows = rows[(rows >= 0) & (rows < self.height)]
        self.image[:, cols] = col
        self.image[rows, :] = col
        if axis_color is not None:
            acol = _as_color(axis_color)
            c0 = int(math.floor((0.0 - self._xmin) * self.scale))
            r0 = int(math.floor((self._ymax - 0.0) * self.scale))
            if 0 <= c0 < self.width and xmin <= 0.0 <= xmax:
                self.image[:, c0] = acol
            if 0 <= r0 < self.height and ymin <= 0.0 <= ymax:
                self.image[r0, :] = acol
        return self

    def disks(self, centers: Any, radius_m: Any, colors: Any) -> "Canvas":
        """Filled disks: centres (K, 2) m, radius scalar or (K,) m, colour(s).

        Every disk covers at least the pixel containing its centre."""
        c = np.asarray(centers, dtype=np.float64).reshape(-1, 2)
        k = c.shape[0]
        if k == 0:
            return self
        cu, cv = self.to_px(c)
        with np.errstate(over="ignore", invalid="ignore"):
            r = np.broadcast_to(np.asarray(radius_m, dtype=np.float64) * self.scale, (k,))
        r = np.maximum(r, 0.5)
        return self._disks_px(cu, cv, r, _as_colors(colors, k))

    def _disks_px(self, cu, cv, r_px, colors) -> "Canvas":
        r_px = np.asarray(r_px, dtype=np.float64)
        r2 = r_px * r_px
        cu0 = np.floor(cu) + 0.5
        cv0 = np.floor(cv) + 0.5

        def inside(pu, pv, idx):
            d2 = (pu - cu[idx, None]) ** 2 + (pv - cv[idx, None]) ** 2
            # the pixel containing the centre is always set
            own = (pu == cu0[idx, None]) & (pv == cv0[idx, None])
            return (d2 <= r2[idx, None]) | own

        self._fill_regions(cu, cv, r_px + 1.0, inside, colors)
        return self

    def disk(self, center_xy: Any, radius_m: float, color: Any) -> "Canvas":
        """A filled disk."""
        return self.disks(np.reshape(np.asarray(center_xy, dtype=np.float64), (1, 2)), radius_m, color)

    def circle(self, center_xy: Any, radius_m: float, color: Any, thickness_px: float = 1) -> "Canvas":
        """A circle outline of width ``thickness_px`` pixels."""
        c = np.asarray(center_xy, dtype=np.float64).reshape(1, 2)
        cu, cv = self.to_px(c)
        with np.errstate(over="ignore", invalid="ignore"):
            r = float(radius_m) * self.scale
        half = max(0.5 * float(thickness_px), 0.5)
        col = _as_color(color)

        def inside(pu, pv, idx):
            d = np.hypot(pu - cu[idx, None], pv - cv[idx, None])
            return np.abs(d - r) <= half

        ext = np.array([r + half + 1.0])
        if not np.isfinite(ext[0]):
            return self
        # an enormous circle: clip its bounding box with a finite extent
        self._fill_regions(cu, cv, ext, inside, col)
        return self

    def segments(
        self, p: Any, q: Any, colors: Any, thickness_px: float = 1, dash_px: float | None = None
    ) -> "Canvas":
        """K line segments ``p[k] -> q[k]`` (each (K, 2) m) in one batch."""
        p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
        q = np.asarray(q, dtype=np.float64).reshape(-1, 2)
        if p.shape != q.shape:
            raise ValueError(f"segment endpoints differ in shape: {p.shape} vs {q.shape}")
        k = p.shape[0]
        if k == 0:
            return self
        u0, v0 = self.to_px(p)
        u1, v1 = self.to_px(q)
        self._segments_px(u0, v0, u1, v1, _as_colors(colors, k), thickness_px, dash_px)
        return self

    def line(
        self, p: Any, q: Any, color: Any, thickness_px: float = 1, dash_px: float | None = None
    ) -> "Canvas":
        """A line segment from ``p`` to ``q`` (metres); optionally dashed
        (``dash_px`` on, ``dash_px`` off)."""
        return self.segments([p], [q], color, thickness_px, dash_px)

    def polyline(self, points: Any, color: Any, thickness_px: float = 1) -> "Canvas":
        """Connected segments through ``points`` (T, 2), all drawn at once.

        Segments touching a non-finite point are skipped (so NaN-padded
        trail buffers work)."""
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[-1] != 2:
            pts = pts.reshape(-1, 2)
        return self.polylines(pts[:, None, :], color, thickness_px)

    def polylines(self, points: Any, colors: Any, thickness_px: float = 1) -> "Canvas":
        """N polylines at once: ``points`` (T, N, 2) (polyline n is
        ``points[:, n]``, e.g. a trail buffer), one colour or (N, 3)."""
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 3 or pts.shape[-1] != 2:
            raise ValueError(f"polylines need points of shape (T, N, 2), got {pts.shape}")
        t_len, n = pts.shape[:2]
        if t_len == 0 or n == 0:
            return self
        cols = _pack(_as_colors(colors, n))
        u, v = self.to_px(pts)  # (T, N)
        # the segments (T-1)*N, then each polyline's last vertex as a
        # zero-length segment; inner vertices are drawn once, as starts
        us = np.concatenate([u[:-1].reshape(-1), u[-1]])
        vs = np.concatenate([v[:-1].reshape(-1), v[-1]])
        ue = np.concatenate([u[1:].reshape(-1), u[-1]])
        ve = np.concatenate([v[1:].reshape(-1), v[-1]])
        seg_cols = np.tile(cols, t_len) if cols.ndim else cols
        self._segments_px(us, vs, ue, ve, seg_cols, thickness_px, open_end=True)
        return self

    def triangles(self, a: Any, b: Any, c: Any, colors: Any) -> "Canvas":
        """K filled triangles with vertices a[k], b[k], c[k] ((K, 2) m)."""
        a = np.asarray(a, dtype=np.float64).reshape(-1, 2)
        b = np.asarray(b, dtype=np.float64).reshape(-1, 2)
        c = np.asarray(c, dtype=np.float64).reshape(-1, 2)
        k = a.shape[0]
        if k == 0:
            return self
        au, av = self.to_px(a)
        bu, bv = self.to_px(b)
        cu, cv = self.to_px(c)
        self._triangles_px(au, av, bu, bv, cu, cv, _as_colors(colors, k))
        return self

    def _triangles_px(self, au, av, bu, bv, cu, cv, colors) -> None:
        mu = (au + bu + cu) / 3.0
        mv = (av + bv + cv) / 3.0
        with np.errstate(over="ignore", invalid="ignore"):
            ext = np.sqrt(
                np.maximum.reduce([(au - mu) ** 2 + (av - mv) ** 2,
                                   (bu - mu) ** 2 + (bv - mv) ** 2,
                                   (cu - mu) ** 2 + (cv - mv) ** 2])
            ) + 1.0
        # orientation: make all edge functions non-negative inside
        area = (bu - au) * (cv - av) - (bv - av) * (cu - au)
        sgn = np.where(area < 0, -1.0, 1.0)
        eps = 1e-9

        def inside(pu, pv, idx):
            s = sgn[idx, None]
            ok = np.ones(pu.shape, dtype=bool)
            for (xu, xv, yu, yv) in ((au, av, bu, bv), (bu, bv, cu, cv), (cu, cv, au, av)):
                e = (yu[idx, None] - xu[idx, None]) * (pv - xv[idx, None]) - (
                    yv[idx, None] - xv[idx, None]
                ) * (pu - xu[idx, None])
                ok &= e * s >= -eps
            return ok

        self._fill_regions(mu, mv, ext, inside, colors)

    def triangle(self, a: Any, b: Any, c: Any, color: Any) -> "Canvas":
        """A filled triangle."""
        return self.triangles([a], [b], [c], color)

    def arrows(
        self,
        p: Any,
        q: Any,
        colors: Any,
        thickness_px: float = 1,
        head_px: float = 7.0,
        dash_px: float | None = None,
    ) -> "Canvas":
        """K arrows ``p[k] -> q[k]``: a (possibly dashed) shaft and a small
        filled head of length ``head_px`` whose tip is at ``q[k]``."""
        p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
        q = np.asarray(q, dtype=np.float64).reshape(-1, 2)
        if p.shape != q.shape:
            raise ValueError(f"arrow endpoints differ in shape: {p.shape} vs {q.shape}")
        k = p.shape[0]
        if k == 0:
            return self
        cols = _as_colors(colors, k)
        u0, v0 = self.to_px(p)
        u1, v1 = self.to_px(q)
        du, dv = u1 - u0, v1 - v0
        with np.errstate(over="ignore", invalid="ignore"):
            length = np.hypot(du, dv)
            hl = np.minimum(float(head_px), 0.6 * length)
            safe = np.where(length > 0, length, 1.0)
            eu, ev = du / safe, dv / safe
            bu, bv = u1 - hl * eu, v1 - hl * ev  # base of the head
            hw = 0.45 * hl
            nu, nv = -ev, eu
        self._segments_px(u0, v0, bu, bv, cols, thickness_px, dash_px)
        has_head = np.isfinite(length) & (length > 0)
        if has_head.any():
            i = np.flatnonzero(has_head)
            self._triangles_px(
                u1[i], v1[i],
                bu[i] + hw[i] * nu[i], bv[i] + hw[i] * nv[i],
                bu[i] - hw[i] * nu[i], bv[i] - hw[i] * nv[i],
                cols[i],
            )
        return self

    def arrow(
        self,
        p: Any,
        q: Any,
        color: Any,
        thickness_px: float = 1,
        head_px: float = 7.0,
        dash_px: float | None = None,
    ) -> "Canvas":
        """A line from ``p`` to ``q`` with a small head at ``q``."""
        return self.arrows([p], [q], color, thickness_px, head_px, dash_px)

    def crosses(self, centers: Any, size_px: float, colors: Any, thickness_px: float = 1) -> "Canvas":
        """K 'x' marks, each ``size_px`` pixels wide, centred on centres (K, 2) m."""
        c = np.asarray(centers, dtype=np.float64).reshape(-1, 2)
        k = c.shape[0]
        if k == 0:
            return self
        cols = _as_colors(colors, k)
        u, v = self.to_px(c)
        h = 0.5 * float(size_px)
        uu = np.concatenate([u - h, u - h])
        vv = np.concatenate([v - h, v + h])
        uq = np.concatenate([u + h, u + h])
        vq = np.concatenate([v + h, v - h])
        both = np.concatenate([cols, cols]) if cols.ndim == 2 else cols
        self._segments_px(uu, vv, uq, vq, np.ascontiguousarray(both), thickness_px)
        return self

    def cross(self, center: Any, size_px: float, color: Any, thickness_px: float = 1) -> "Canvas":
        """An 'x' mark ``size_px`` pixels wide centred on ``center`` (m)."""
        return self.crosses(np.reshape(np.asarray(center, dtype=np.float64), (1, 2)), size_px, color, thickness_px)


# --------------------------------------------------------------------------
# Formation frames
# --------------------------------------------------------------------------


def _xy(a: Any, name: str, lead_shape: tuple[int, ...] | None = None) -> np.ndarray:
    """Array (..., d>=2) -> float (..., 2) (first two axes)."""
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] < 2:
        raise ValueError(f"{name} needs at least 2 coordinates in its last axis, got shape {arr.shape}")
    arr = arr[..., :2]
    if lead_shape is not None and arr.shape[:-1] != lead_shape:
        raise ValueError(f"{name} has shape {arr.shape}, expected {lead_shape + (2,)}")
    return arr


def formation_bounds(
    *point_sets: Any,
    margin: float = 0.1,
    min_span: float = 1.0,
    pad_m: float = 0.2,
) -> tuple[float, float, float, float]:
    """Bounds ``(xmin, xmax, ymin, ymax)`` enclosing all finite points of the
    given arrays (each (..., >=2), None allowed): each axis spans at least
    ``min_span`` metres, then grows by ``margin`` x span + ``pad_m`` on each
    side.  With no finite point the view is centred on the origin."""
    lo = np.full(2, np.inf)
    hi = np.full(2, -np.inf)
    for ps in point_sets:
        if ps is None:
            continue
        a = np.asarray(ps, dtype=np.float64)
        if a.size == 0:
            continue
        if a.ndim == 0 or a.shape[-1] < 2:
            raise ValueError(f"points need at least 2 coordinates in their last axis, got shape {a.shape}")
        a = a[..., :2].reshape(-1, 2)
        # per-axis reductions over strided columns: far faster than axis=0
        amin = np.array([a[:, 0].min(), a[:, 1].min()])
        amax = np.array([a[:, 0].max(), a[:, 1].max()])
        if not (np.all(np.isfinite(amin)) and np.all(np.isfinite(amax))):
            a = a[np.all(np.isfinite(a), axis=1)]
            if a.shape[0] == 0:
                continue
            amin = a.min(axis=0)
            amax = a.max(axis=0)
        lo = np.minimum(lo, amin)
        hi = np.maximum(hi, amax)
    if not np.all(np.isfinite(lo)):
        lo = np.zeros(2)
        hi = np.zeros(2)
    mid = 0.5 * (lo + hi)
    span = np.maximum(hi - lo, float(min_span))
    half = 0.5 * span + float(margin) * span + float(pad_m)
    return (
        float(mid[0] - half[0]),
        float(mid[0] + half[0]),
        float(mid[1] - half[1]),
        float(mid[1] + half[1]),
    )


def _index_array(idx: Any, n: int, name: str) -> np.ndarray:
    if idx is None:
        return np.zeros(0, dtype=np.int64)
    a = np.asarray(idx)
    if a.dtype == bool:
        if a.shape != (n,):
            raise ValueError(f"boolean {name} must have shape ({n},), got {a.shape}")
        return np.flatnonzero(a)
    a = a.reshape(-1)
    if a.size == 0:
        return np.zeros(0, dtype=np.int64)
    if not np.issubdtype(a.dtype, np.integer):
        if not np.all(np.equal(np.mod(a, 1), 0)):
            raise ValueError(f"{name} must hold integer follower indices")
    a = a.astype(np.int64)
    if a.min() < 0 or a.max() >= n:
        raise ValueError(f"{name} holds an index outside 0..{n - 1}: {a.tolist()}")
    return a


def render_formation(
    positions: Any,
    headings: Any = None,
    leader: Any = None,
    leader_heading: float | None = None,
    slots: Any = None,
    edges: Iterable[tuple[int, int]] | np.ndarray | None = (),
    pinned: Any = (),
    trails: Any = None,
    leader_trail: Any = None,
    bounds: Sequence[float] | None = None,
    size: tuple[int, int] = (480, 480),
    robot_radius: float = 0.08,
) -> np.ndarray:
    """Draw one formation frame; returns a new uint8 array (H, W, 3).

    Parameters
    ----------
    positions:
        (N, d>=2) follower positions (only the first two axes are drawn, so
        high-order-integrator states can be passed as is).
    headings:
        (N,) heading angles in radians (0 = +x, counter-clockwise), or None
        for no heading lines.
    leader:
        (d>=2,) virtual-leader position, or None to draw no leader.
    leader_heading:
        Leader heading (rad): leader drawn as a black triangle pointing that
        way; None: black disk.
    slots:
        (N, d>=2) desired follower positions, drawn as small 'x' marks in the
        follower's colour; None to skip.
    edges:
        Follower pairs ``(j, i)`` meaning j -> i (i receives from j): thin
        grey arrows between current positions (a reciprocal pair is drawn
        as two parallel arrows).
    pinned:
        Indices (or a boolean (N,) mask) of followers receiving from the
        leader: dashed dark arrows leader -> follower.
    trails:
        (T, N, d>=2) past follower positions (oldest first; NaN rows are
        skipped), drawn as thin lines in each follower's (lightened) colour.
    leader_trail:
        (T, d>=2) past leader positions, a thin black line.
    bounds:
        (xmin, xmax, ymin, ymax) in metres; None: :func:`formation_bounds`
        of everything drawn (min span 1 m, with a margin).  Pass fixed
        bounds for a steady camera over an episode.
    size:
        ``(height, width)`` in pixels.
    robot_radius:
        Disk radius in metres (drawn at least 3 px wide).

    Draw order: background, grid (every 0.5 m), trails, edges, slots,
    followers (+ heading lines), leader.
    """
    pos = _xy(positions, "positions").reshape(-1, 2) if np.asarray(positions).size else np.zeros((0, 2))
    n = pos.shape[0]
    hd = None
    if headings is not None:
        hd = np.asarray(headings, dtype=np.float64).reshape(-1)
        if hd.shape != (n,):
            raise ValueError(f"headings must have shape ({n},), got {hd.shape}")
    ld = None if leader is None else _xy(leader, "leader").reshape(-1)
    if ld is not None and ld.shape != (2,):
        raise ValueError(f"leader must be one point, got shape {np.asarray(leader).shape}")
    sl = None
    if slots is not None:
        sl = _xy(slots, "slots", (n,)) if n else np.zeros((0, 2))
    tr = None
    if trails is not None:
        t_arr = np.asarray(trails, dtype=np.float64)
        if t_arr.size:
            if t_arr.ndim != 3 or t_arr.shape[1] != n:
                raise ValueError(f"trails must have shape (T, {n}, 2), got {t_arr.shape}")
            tr = _xy(t_arr, "trails")
    ltr = None
    if leader_trail is not None:
        lt_arr = np.asarray(leader_trail, dtype=np.float64)
        if lt_arr.size:
            if lt_arr.ndim != 2:
                raise ValueError(f"leader_trail must have shape (T, 2), got {lt_arr.shape}")
            ltr = _xy(lt_arr, "leader_trail")
    if edges is None:
        e = np.zeros((0, 2), dtype=np.int64)
    else:
        e = np.asarray(list(edges) if not isinstance(edges, np.ndarray) else edges)
        if e.size == 0:
            e = np.zeros((0, 2), dtype=np.int64)
        elif e.ndim != 2 or e.shape[1] != 2:
            raise ValueError(f"edges must be pairs (j, i), got shape {e.shape}")
        e = _index_array(e.reshape(-1), n, "edges").reshape(-1, 2)
    pin = _index_array(pinned, n, "pinned")

    h, w = (int(s) for s in size)
    if bounds is None:
        bounds = formation_bounds(pos, ld, sl, tr, ltr, pad_m=max(0.2, 2.0 * float(robot_radius)))
    canvas = Canvas(h, w, bounds)
    canvas.grid(0.5)
    s = canvas.scale
    r_px = max(float(robot_radius) * s, 3.0)
    r_w = r_px / s

    # trails --------------------------------------------------------------
    if tr is not None and tr.shape[0] >= 2 and n:
        canvas.polylines(tr, _TRAIL_PALETTE[np.arange(n) % len(_TRAIL_PALETTE)], 1)
    if ltr is not None and ltr.shape[0] >= 2:
        canvas.polyline(ltr, LEADER_TRAIL_COLOR, 1)

    # edges ---------------------------------------------------------------
    gap = r_w + 2.0 / s
    if e.shape[0]:
        e = e[e[:, 0] != e[:, 1]]
    if e.shape[0]:
        src = pos[e[:, 0]]
        dst = pos[e[:, 1]]
        d = dst - src
        ln = np.hypot(d[:, 0], d[:, 1])
        ok = np.isfinite(ln) & (ln > 2.0 * gap + 4.0 / s)
        pairs = {(int(a), int(b)) for a, b in e}
        recip = np.array([(int(b), int(a)) in pairs for a, b in e], dtype=bool)
        with np.errstate(invalid="ignore", divide="ignore"):
            unit = d / np.where(ln > 0, ln, 1.0)[:, None]
        normal = np.stack([unit[:, 1], -unit[:, 0]], axis=1)  # right-hand side
        off = np.where(recip, 2.5 / s, 0.0)[:, None] * normal
        p = src + gap * unit + off
        q = dst - gap * unit + off
        canvas.arrows(p[ok], q[ok], EDGE_COLOR, 1, head_px=7.0)
    if ld is not None and pin.size and np.all(np.isfinite(ld)):
        dst = pos[pin]
        d = dst - ld
        ln = np.hypot(d[:, 0], d[:, 1])
        ok = np.isfinite(ln) & (ln > 2.0 * gap + 4.0 / s)
        with np.errstate(invalid="ignore", divide="ignore"):
            unit = d / np.where(ln > 0, ln, 1.0)[:, None]
        canvas.arrows(ld + gap * unit[ok], dst[ok] - gap * unit[ok], PIN_EDGE_COLOR, 1, head_px=7.0, dash_px=4.0)

    # desired slots -------------------------------------------------------
    if sl is not None and n:
        canvas.crosses(sl, max(7.0, 1.2 * r_px), FOLLOWER_PALETTE[np.arange(n) % len(FOLLOWER_PALETTE)], 2)

    # followers -----------------------------------------------------------
    if n:
        cols = FOLLOWER_PALETTE[np.arange(n) % len(FOLLOWER_PALETTE)]
        cu, cv = canvas.to_px(pos)
        canvas._disks_px(cu, cv, np.full(n, r_px + 1.0), np.asarray(OUTLINE_COLOR, np.uint8))
        canvas._disks_px(cu, cv, np.full(n, r_px), cols)
        if hd is not None:
            dirs = np.stack([np.cos(hd), np.sin(hd)], axis=1)
            canvas.segments(pos, pos + 1.8 * r_w * dirs, HEADING_COLOR, 2)

    # leader --------------------------------------------------------------
    if ld is not None and np.all(np.isfinite(ld)):
        if leader_heading is not None and math.isfinite(float(leader_heading)):
            th = float(leader_heading)
            f = np.array([math.cos(th), math.sin(th)])
            nrm = np.array([-f[1], f[0]])
            rl = 1.15 * r_w
            tip = ld + 1.7 * rl * f
            b1 = ld - 0.9 * rl * f + 1.0 * rl * nrm
            b2 = ld - 0.9 * rl * f - 1.0 * rl * nrm
            canvas.triangle(tip, b1, b2, LEADER_COLOR)
        else:
            canvas.disk(ld, 1.1 * r_w, LEADER_COLOR)
    return canvas.image


# --------------------------------------------------------------------------
# PNG output (stdlib zlib, no imaging library)
# --------------------------------------------------------------------------


def save_png(path: str | os.PathLike, frame: np.ndarray) -> None:
    """Write a uint8 (H, W, 3) RGB or (H, W) grey frame as a PNG file."""
    a = np.asarray(frame)
    if a.dtype != np.uint8:
        raise ValueError(f"frame must be uint8, got {a.dtype}")
    if a.ndim == 2:
        color_type, ch = 0, 1
        a = a[:, :, None]
    elif a.ndim == 3 and a.shape[2] in (3, 4):
        ch = a.shape[2]
        color_type = 2 if ch == 3 else 6
    else:
        raise ValueError(f"frame must be (H, W), (H, W, 3) or (H, W, 4), got {a.shape}")
    h, w = a.shape[:2]
    raw = np.zeros((h, 1 + w * ch), dtype=np.uint8)  # filter byte 0 per row
    raw[:, 1:] = a.reshape(h, w * ch)

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n"
    png += chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, color_type, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw.tobytes(), 6))
    png += chunk(b"IEND", b"")
    with open(path, "wb") as fh:
        fh.write(png)


# --------------------------------------------------------------------------
# Human rendering
# --------------------------------------------------------------------------

_HUMAN: dict[str, Any] = {}

_NO_DISPLAY_MSG = (
    "human rendering needs a display ({why}); use render_mode='rgb_array' "
    "and save frames (ftform_env.render.save_png) instead"
)


def _has_display() -> tuple[bool, str]:
    if sys.platform.startswith("linux") or "bsd" in sys.platform:
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            return False, "$DISPLAY is not set"
    return True, ""


def show_human(frame: np.ndarray) -> None:
    """Show ``frame`` (uint8 (H, W, 3)) in a window reused across calls.

    Uses an interactive matplotlib figure when matplotlib has a GUI backend,
    else a pygame window.  Raises RuntimeError when there is no display or
    neither library can open a window.
    """
    a = np.asarray(frame)
    if a.dtype != np.uint8 or a.ndim != 3 or a.shape[2] != 3:
        raise ValueError(f"frame must be uint8 (H, W, 3), got {a.dtype} {a.shape}")
    ok, why = _has_display()
    if not ok:
        raise RuntimeError(_NO_DISPLAY_MSG.format(why=why))
    kind = _HUMAN.get("kind")
    if kind == "mpl" and _show_mpl(a):
        return
    if kind == "pygame" and _show_pygame(a):
        return
    errors = []
    for name, fn in (("matplotlib", _show_mpl), ("pygame", _show_pygame)):
        try:
            if fn(a):
                return
            errors.append(f"{name}: no interactive backend")
        except ImportError as exc:
            errors.append(f"{name}: not installed ({exc})")
        except Exception as exc:  # a GUI toolkit failing to open a window
            errors.append(f"{name}: {exc!r}")
    raise RuntimeError(_NO_DISPLAY_MSG.format(why="; ".join(errors)))


def _show_mpl(a: np.ndarray) -> bool:
    import matplotlib  # noqa: PLC0415 - lazy on purpose

    backend = str(matplotlib.get_backend()).lower()
    if backend in ("agg", "pdf", "ps", "svg", "cairo", "template", "pgf") or "inline" in backend:
        return False
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig = _HUMAN.get("fig") if _HUMAN.get("kind") == "mpl" else None
    if fig is None or not plt.fignum_exists(fig.number) or _HUMAN["im"].get_array().shape != a.shape:
        if fig is not None and plt.fignum_exists(fig.number):
            plt.close(fig)
        plt.ion()
        h, w = a.shape[:2]
        fig = plt.figure("ftform", figsize=(w / 100.0, h / 100.0), dpi=100)
        fig.clf()
        ax = fig.add_axes((0, 0, 1, 1))
        ax.set_axis_off()
        im = ax.imshow(a, interpolation="nearest")
        _HUMAN.clear()
        _HUMAN.update(kind="mpl", fig=fig, im=im)
        plt.show(block=False)
    else:
        _HUMAN["im"].set_data(a)
    fig.canvas.draw_idle()
    fig.canvas.flush_events()
    plt.pause(0.001)
    return True


def _show_pygame(a: np.ndarray) -> bool:
    import pygame  # noqa: PLC0415 - lazy on purpose

    h, w = a.shape[:2]
    screen = _HUMAN.get("screen") if _HUMAN.get("kind") == "pygame" else None
    if screen is None or screen.get_size() != (w, h):
        pygame.init()
        pygame.display.init()
        screen = pygame.display.set_mode((w, h))
        pygame.display.set_caption("ftform")
        _HUMAN.clear()
        _HUMAN.update(kind="pygame", screen=screen, pygame=pygame)
    pygame.event.pump()
    pygame.surfarray.blit_array(screen, np.ascontiguousarray(a.transpose(1, 0, 2)))
    pygame.display.flip()
    return True


def close_human() -> None:
    """Close the window opened by :func:`show_human` (no-op if none)."""
    kind = _HUMAN.get("kind")
    try:
        if kind == "mpl":
            import matplotlib.pyplot as plt  # noqa: PLC0415

            plt.close(_HUMAN["fig"])
        elif kind == "pygame":
            pg = _HUMAN["pygame"]
            pg.display.quit()
    finally:
        _HUMAN.clear()
