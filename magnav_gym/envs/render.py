"""Numpy-only side-view renderer for the magnetic-navigation env (no physics here: pure drawing from values).

``render_frame`` returns an RGB ``uint8`` array of shape ``(height, width, 3)``. It is deterministic (the
same inputs give the same array) and needs only numpy. Shapes are rasterised against pixel centres
(cached per frame size): discs as boolean masks over their bounding box, convex polygons (the rotated magnet
halves, the arrow shaft and head, markers) by scanlines -- per pixel row the span of centres that pass all
the polygon's edge (half-plane) tests -- and axis-aligned bars by slicing. A 640x360 frame costs ~1-2 ms.

Layout (side view, x to the right, z up, **one scale for x and z**, so the geometry is honest):

* ``scale = width / (2 * view_half_width)`` pixels per metre (640 px over 80 mm = 8 px/mm by default).
* A dark HUD strip at the top (``height // 12`` px) holds the normal-force gauge (left), its value in uN,
  and the time ``t=...s`` (right), plus an optional progress bar when ``t_max`` is given.
* Below it the channel: wall, fluid band of height ``channel_height`` (4 mm) with the ceiling line at
  ``z = channel_height`` and the floor line at ``z = 0``, then the bottom wall with x ticks fixed in world
  coordinates (so camera motion is visible; the x = 0 tick is longer), then the magnet region. With the
  default sizes a 20 mm magnet at depth 22.5 mm stays fully in frame at any tilt.
* Camera: horizontally centred on the midpoint of the MO x and the magnet x, then clamped so that the MO is
  always in view. If the magnet centre is then out of frame, a small red/blue marker is drawn at the frame
  edge on the side where it is; likewise an off-screen ``x_ref`` is shown as an edge triangle.

Drawn items: the MO as a disc of radius ``radius`` at ``(x, radius)`` coloured by regime
(``REGIME_COLORS``: 0 rest grey, 1 slide orange, 2 roll green, 3 roll_slip purple; other values grey); the
magnet as a square of side ``magnet_side`` centred at ``(x_m, radius - depth)`` rotated by ``theta_m``
about +y with the magnetisation along ``(sin theta, cos theta)`` in (x, z) -- so theta > 0 tilts the north
pole toward +x, matching ``physics.field`` -- north half red, south half blue; a dashed vertical line across
the channel and a triangle in the floor wall at ``x_ref``; the force on the MO as an arrow from the MO centre
along ``(force_x, force_z)``, ``ARROW_PX_PER_SCALE`` px per ``force_scale`` newton, capped at
``ARROW_MAX_FRAC * min(width, height)`` px and so that its tip stays below the HUD and inside the frame
(a capped arrow is drawn magenta instead of near-black; forces under ``ARROW_MIN_PX`` px draw no arrow);
the normal-force gauge filling ``normal_force / (1.5 n_limit)`` of its length (clipped to [0, 1]) with a
white mark at ``n_limit``, green below and red above ``n_limit``.

Non-finite inputs raise ``ValueError``; so do non-positive sizes/scales (``n_limit``, ``force_scale``,
``radius``, ``magnet_side``, ``view_half_width``, ``channel_height``, ``t_max``) and frames smaller than
``MIN_WIDTH`` x ``MIN_HEIGHT``. Any finite state values (positions, angles, forces, time) are accepted.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from ..params import UserInputError

__all__ = [
    "render_frame", "view_geometry", "gauge_rect", "ViewGeometry",
    "REGIME_COLORS", "NORTH_COLOR", "SOUTH_COLOR", "GAUGE_OK_COLOR", "GAUGE_OVER_COLOR",
    "ARROW_PX_PER_SCALE", "ARROW_MAX_FRAC", "ARROW_MIN_PX", "MIN_WIDTH", "MIN_HEIGHT",
]

# ----------------------------------------------------------------------------------------------- colours
REGIME_COLORS = {
    0: (150, 150, 150),  # rest
    1: (255, 140, 0),  # slide
    2: (40, 170, 60),  # roll
    3: (140, 60, 200),  # roll_slip
}
UNKNOWN_REGIME_COLOR = (150, 150, 150)
NORTH_COLOR = (215, 40, 40)
SOUTH_COLOR = (40, 80, 215)
GAUGE_OK_COLOR = (60, 200, 90)
GAUGE_OVER_COLOR = (235, 30, 30)

_BG = (246, 246, 242)
_HUD_BG = (38, 42, 50)
_FLUID = (205, 228, 246)
_WALL = (172, 176, 182)
_LINE = (70, 74, 82)
_OUTLINE = (30, 30, 34)
_REF = (0, 150, 150)
_ARROW = (25, 25, 25)
_ARROW_CAPPED = (220, 0, 160)
_GAUGE_BG = (85, 90, 100)
_GAUGE_MARK = (255, 255, 255)
_TEXT = (230, 232, 236)
_PROGRESS = (120, 170, 255)

ARROW_PX_PER_SCALE = 40.0
ARROW_MAX_FRAC = 0.45
ARROW_MIN_PX = 1.5
MIN_WIDTH = 64
MIN_HEIGHT = 48
_PAD_PX = 9  # ceiling-wall thickness between the HUD and the ceiling line

# ------------------------------------------------------------------------------------------- 3x5 glyphs
_GLYPHS_SRC = {
    "0": ("111", "101", "101", "101", "111"),
    "1": ("010", "110", "010", "010", "111"),
    "2": ("111", "001", "111", "100", "111"),
    "3": ("111", "001", "111", "001", "111"),
    "4": ("101", "101", "111", "001", "001"),
    "5": ("111", "100", "111", "001", "111"),
    "6": ("111", "100", "111", "101", "111"),
    "7": ("111", "001", "001", "001", "001"),
    "8": ("111", "101", "111", "101", "111"),
    "9": ("111", "101", "111", "001", "111"),
    ".": ("000", "000", "000", "000", "010"),
    "-": ("000", "000", "111", "000", "000"),
    "=": ("000", "111", "000", "111", "000"),
    " ": ("000", "000", "000", "000", "000"),
    "s": ("000", "011", "100", "011", "110"),
    "t": ("010", "111", "010", "010", "011"),
    "u": ("000", "000", "101", "101", "111"),
    "N": ("101", "111", "111", "111", "101"),
}
_GLYPHS = {k: np.array([[c == "1" for c in row] for row in v], dtype=bool) for k, v in _GLYPHS_SRC.items()}


@functools.lru_cache(maxsize=256)
def _glyph(ch: str, k: int) -> np.ndarray:
    g = np.kron(_GLYPHS.get(ch, _GLYPHS[" "]), np.ones((k, k), dtype=bool))
    g.setflags(write=False)
    return g


# --------------------------------------------------------------------------------------------- geometry
class ViewGeometry(NamedTuple):
    """World (m) to pixel mapping of one frame: ``col = col0 + (x - cx) * scale``, ``row = floor_row - z * scale``."""

    cx: float  # world x at the horizontal frame centre (m)
    scale: float  # px per m, same for x and z
    col0: float  # pixel column of cx (= width / 2)
    floor_row: float  # pixel row of z = 0
    ceiling_row: float  # pixel row of z = channel_height
    hud_h: int  # HUD strip height (px)

    def col(self, xw: float) -> float:
        return _px(self.col0, xw - self.cx, self.scale)

    def row(self, zw: float) -> float:
        return _px(self.floor_row, -zw, self.scale)


_PX_LIMIT = 1.0e5  # pixel coordinates are clipped to +-this before any integer conversion


def _px(origin: float, offset: float, scale: float) -> float:
    v = origin + offset * scale  # python floats: overflow gives +-inf, never an exception
    if v != v:  # nan from inf - inf
        return 0.0
    return min(max(v, -_PX_LIMIT), _PX_LIMIT)


def _hud_height(height: int) -> int:
    return max(12, height // 12)


def view_geometry(*, x: float, x_m: float, radius: float = 1e-3, view_half_width: float = 0.04,
                  channel_height: float = 4e-3, width: int = 640, height: int = 360) -> ViewGeometry:
    """The camera of ``render_frame`` for these inputs (exposed for tests and overlays)."""
    scale = width / (2.0 * view_half_width)
    mid = 0.5 * x + 0.5 * x_m  # no overflow for |x|, |x_m| near float max
    lim = max(view_half_width - 1.5 * radius - 6.0 / scale, 0.0)
    cx = min(max(mid, x - lim), x + lim)
    hud_h = _hud_height(height)
    ceiling_row = float(hud_h + _PAD_PX)
    floor_row = ceiling_row + channel_height * scale
    return ViewGeometry(cx=cx, scale=scale, col0=width / 2.0, floor_row=floor_row, ceiling_row=ceiling_row,
                        hud_h=hud_h)


def gauge_rect(width: int, height: int) -> tuple[int, int, int, int]:
    """(row0, row1, col0, col1) of the normal-force gauge bar (half-open pixel ranges)."""
    hud_h = _hud_height(height)
    r0 = max(2, round(hud_h * 0.28))
    r1 = max(r0 + 2, hud_h - r0)
    c0 = 8
    c1 = c0 + max(30, int(0.3 * width))
    return r0, r1, c0, c1


# ------------------------------------------------------------------------------------------ rasterisers
@functools.lru_cache(maxsize=8)
def _pixel_centres(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    xs = np.arange(width, dtype=np.float64) + 0.5
    ys = np.arange(height, dtype=np.float64) + 0.5
    xs.setflags(write=False)
    ys.setflags(write=False)
    return xs, ys


def _bbox(img: np.ndarray, c0: float, c1: float, r0: float, r1: float):
    h, w = img.shape[:2]
    i0 = max(int(math.floor(r0)), 0)
    i1 = min(int(math.ceil(r1)) + 1, h)
    j0 = max(int(math.floor(c0)), 0)
    j1 = min(int(math.ceil(c1)) + 1, w)
    if i0 >= i1 or j0 >= j1:
        return None
    return i0, i1, j0, j1


def _fill_rect(img: np.ndarray, r0: float, r1: float, c0: float, c1: float, color) -> None:
    """Fill pixel rows [r0, r1) and columns [c0, c1) (rounded, clipped)."""
    h, w = img.shape[:2]
    i0 = min(max(int(round(r0)), 0), h)
    i1 = min(max(int(round(r1)), 0), h)
    j0 = min(max(int(round(c0)), 0), w)
    j1 = min(max(int(round(c1)), 0), w)
    if i0 < i1 and j0 < j1:
        img[i0:i1, j0:j1] = color


def _fill_circle(img: np.ndarray, cc: float, cr: float, r: float, color) -> None:
    box = _bbox(img, cc - r, cc + r, cr - r, cr + r)
    if box is None:
        return
    i0, i1, j0, j1 = box
    xs, ys = _pixel_centres(img.shape[1], img.shape[0])
    dx = xs[j0:j1] - cc
    dy = ys[i0:i1] - cr
    mask = dy[:, None] ** 2 + dx[None, :] ** 2 <= r * r
    img[i0:i1, j0:j1][mask] = color


def _fill_polygon(img: np.ndarray, verts, color) -> None:
    """Convex polygon (any orientation) by scanlines: per pixel row, the span of pixel centres inside it."""
    h, w = img.shape[:2]
    v = [(float(a), float(b)) for a, b in verts]
    ys_v = [b for _, b in v]
    i0 = max(int(math.floor(min(ys_v) - 0.5)), 0)
    i1 = min(int(math.ceil(max(ys_v) - 0.5)) + 1, h)
    if i0 >= i1:
        return
    yc = np.arange(i0, i1, dtype=np.float64) + 0.5
    lo = np.full(yc.shape, np.inf)
    hi = np.full(yc.shape, -np.inf)
    n = len(v)
    for k in range(n):
        ax, ay = v[k]
        bx, by = v[(k + 1) % n]
        if ay == by:
            continue
        tt = (yc - ay) / (by - ay)
        ok = (tt >= 0.0) & (tt <= 1.0)
        xi = ax + tt * (bx - ax)
        lo = np.where(ok, np.minimum(lo, xi), lo)
        hi = np.where(ok, np.maximum(hi, xi), hi)
    ok = hi >= lo
    if not ok.any():
        return
    j0 = np.zeros(yc.shape, dtype=np.int64)
    j1 = np.zeros(yc.shape, dtype=np.int64)
    j0[ok] = np.clip(np.ceil(lo[ok] - 0.5), 0, w)
    j1[ok] = np.clip(np.floor(hi[ok] - 0.5) + 1, 0, w)
    c = np.asarray(color, dtype=np.uint8)
    for i, a, b in zip(range(i0, i1), j0.tolist(), j1.tolist()):
        if a < b:
            img[i, a:b] = c


def _draw_text(img: np.ndarray, text: str, col: int, row: int, k: int, color) -> None:
    h, w = img.shape[:2]
    for ch in text:
        g = _glyph(ch, k)
        gh, gw = g.shape
        if 0 <= row and row + gh <= h and 0 <= col and col + gw <= w:
            img[row:row + gh, col:col + gw][g] = color
        col += gw + k


def _text_width(text: str, k: int) -> int:
    return len(text) * 4 * k - k if text else 0


# ---------------------------------------------------------------------------------------------- scenery
@functools.lru_cache(maxsize=8)
def _background(width: int, height: int, floor_row: float, ceiling_row: float, hud_h: int) -> np.ndarray:
    img = np.empty((height, width, 3), dtype=np.uint8)
    img[:] = _BG
    wall_bottom = floor_row + max(6.0, 0.02 * height)
    _fill_rect(img, hud_h, ceiling_row, 0, width, _WALL)  # ceiling wall
    _fill_rect(img, ceiling_row, floor_row, 0, width, _FLUID)  # fluid
    _fill_rect(img, floor_row, wall_bottom, 0, width, _WALL)  # floor wall
    _fill_rect(img, ceiling_row - 1, ceiling_row + 1, 0, width, _LINE)  # ceiling line
    _fill_rect(img, floor_row - 1, floor_row + 1, 0, width, _LINE)  # floor line
    _fill_rect(img, 0, hud_h, 0, width, _HUD_BG)
    img.setflags(write=False)
    return img


def _draw_ticks(img: np.ndarray, g: ViewGeometry, width: int, height: int) -> None:
    half = (width / 2.0) / g.scale
    if not abs(g.cx) < 1e9:  # ticks would be meaningless at float resolution
        return
    spacing = 1e-3
    for s in (1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3, 1e-2, 2e-2, 5e-2, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0):
        spacing = s
        if s * g.scale >= 30.0:
            break
    k0 = math.ceil((g.cx - half) / spacing)
    k1 = math.floor((g.cx + half) / spacing)
    if k1 - k0 > 1000:
        return
    wall_h = max(6.0, 0.02 * height)
    for k in range(k0, k1 + 1):
        c = g.col(k * spacing)
        length = wall_h if k == 0 else 0.5 * wall_h
        col = _OUTLINE if k == 0 else _LINE
        j = math.floor(c)
        _fill_rect(img, g.floor_row + 1, g.floor_row + 1 + length, j, j + (2 if k == 0 else 1), col)


def _edge_arrow(img: np.ndarray, col: float, row: float, direction: int, size: float, color) -> None:
    """Triangle pointing left (-1) or right (+1) with its tip at (col, row)."""
    _fill_polygon(img, [(col, row), (col - direction * size, row - 0.6 * size),
                        (col - direction * size, row + 0.6 * size)], color)


# ---------------------------------------------------------------------------------------------- checks
def _finite(name: str, v) -> float:
    f = float(v)
    if not math.isfinite(f):
        raise UserInputError(f"render_frame: {name} = {v!r} is not finite")
    return f


def _positive(name: str, v) -> float:
    f = _finite(name, v)
    if f <= 0.0:
        raise UserInputError(f"render_frame: {name} = {v!r} must be > 0")
    return f


# ---------------------------------------------------------------------------------------------- render
def render_frame(*, x, x_m, theta_m, x_ref, normal_force, force_x, force_z, n_limit=3e-6, force_scale=1e-6,
                 radius=1e-3, magnet_side=0.02, depth=0.0225, view_half_width=0.04, width=640, height=360,
                 regime=0, t=0.0, t_max=None, channel_height=4e-3) -> np.ndarray:
    """Side view of the channel, MO, magnet, reference, force and normal-force gauge.

    Args (SI units):
        x: MO centre x (m); the MO is drawn at (x, radius), resting on the floor z = 0.
        x_m, theta_m: magnet centre x (m) and tilt about +y (rad; > 0 turns the north pole toward +x).
        x_ref: reference x (m).
        normal_force: wall normal force on the MO (N); gauge = normal_force / (1.5 n_limit), red above n_limit.
        force_x, force_z: force drawn as an arrow from the MO centre (N); 1 force_scale = 40 px, capped.
        radius, magnet_side, depth: MO radius, magnet edge, magnet-centre to MO-centre depth (m).
        view_half_width: half the horizontal field of view (m); x and z share the scale.
        width, height: frame size (px).
        regime: 0 rest, 1 slide, 2 roll, 3 roll_slip (MO colour).
        t: time (s) shown in the HUD; t_max: optional episode length (s) for a progress bar.
        channel_height: fluid channel height (m).

    Returns:
        ``np.ndarray`` of shape (height, width, 3), dtype uint8, RGB (a fresh, writable array).
    """
    x = _finite("x", x)
    x_m = _finite("x_m", x_m)
    theta_m = _finite("theta_m", theta_m)
    x_ref = _finite("x_ref", x_ref)
    normal_force = _finite("normal_force", normal_force)
    force_x = _finite("force_x", force_x)
    force_z = _finite("force_z", force_z)
    n_limit = _positive("n_limit", n_limit)
    force_scale = _positive("force_scale", force_scale)
    radius = _positive("radius", radius)
    magnet_side = _positive("magnet_side", magnet_side)
    depth = _finite("depth", depth)
    view_half_width = _positive("view_half_width", view_half_width)
    channel_height = _positive("channel_height", channel_height)
    regime_f = _finite("regime", regime)
    t = _finite("t", t)
    if t_max is not None:
        t_max = _positive("t_max", t_max)
    if isinstance(width, bool) or isinstance(height, bool) or int(width) != width or int(height) != height:
        raise UserInputError(f"render_frame: width, height = {width!r}, {height!r} must be integers")
    width = int(width)
    height = int(height)
    if width < MIN_WIDTH or height < MIN_HEIGHT:
        raise UserInputError(f"render_frame: frame {width}x{height} is smaller than {MIN_WIDTH}x{MIN_HEIGHT}")

    g = view_geometry(x=x, x_m=x_m, radius=radius, view_half_width=view_half_width,
                      channel_height=channel_height, width=width, height=height)
    s = g.scale
    img = _background(width, height, g.floor_row, g.ceiling_row, g.hud_h).copy()
    top = float(g.hud_h)  # world drawing is kept below the HUD (the HUD is redrawn last)

    _draw_ticks(img, g, width, height)

    # --- reference marker: dashed line across the fluid + triangle in the floor wall (edge arrow if off-screen)
    cref = g.col(x_ref)
    wall_h = max(6.0, 0.02 * height)
    if 0.0 <= cref < width:
        dash, gap = 4.0, 3.0
        r = g.ceiling_row + 1
        while r < g.floor_row - 1:
            _fill_rect(img, r, min(r + dash, g.floor_row - 1), cref - 1, cref + 1, _REF)
            r += dash + gap
        tri = min(wall_h, 8.0)
        _fill_polygon(img, [(cref, g.floor_row + 1), (cref - 0.7 * tri, g.floor_row + 1 + tri),
                            (cref + 0.7 * tri, g.floor_row + 1 + tri)], _REF)
    else:
        side = 1 if cref >= width else -1
        tip = width - 2.0 if side > 0 else 2.0
        _edge_arrow(img, tip, 0.5 * (g.ceiling_row + g.floor_row), side, 9.0, _REF)

    # --- magnet: rotated square, north half red (along m = (sin, cos) in x-z), south half blue
    mc = g.col(x_m)
    mr = g.row(radius - depth)
    hs = min(0.5 * magnet_side * s, _PX_LIMIT)
    st, ct = math.sin(theta_m), math.cos(theta_m)
    # pixel-space unit vectors: magnetisation axis (x, z) = (sin, cos) -> (col, row) = (sin, -cos)
    ux, uy = st, -ct
    vx, vy = ct, st
    if hs * (abs(st) + abs(ct)) >= 0.5:
        # corners in pixel space: c + a*u + b*v, a along the magnetisation (north = a > 0)
        def corner(a: float, b: float) -> tuple[float, float]:
            return mc + hs * (a * ux + b * vx), mr + hs * (a * uy + b * vy)

        _fill_polygon(img, [corner(0, -1), corner(1, -1), corner(1, 1), corner(0, 1)], NORTH_COLOR)
        _fill_polygon(img, [corner(-1, -1), corner(0, -1), corner(0, 1), corner(-1, 1)], SOUTH_COLOR)
    if not (0.0 <= mc < width and top <= mr < height):
        ec = min(max(mc, 7.0), width - 7.0)
        er = min(max(mr, top + 7.0), height - 7.0)
        _fill_rect(img, er - 6, er + 6, ec - 6, ec + 6, _OUTLINE)
        _fill_rect(img, er - 5, er, ec - 5, ec + 5, NORTH_COLOR)
        _fill_rect(img, er, er + 5, ec - 5, ec + 5, SOUTH_COLOR)
        if mc < 0.0 or mc >= width:
            side = 1 if mc >= width else -1
            _edge_arrow(img, ec - side * 8, er, side, 7.0, _OUTLINE)

    # --- MO: disc with a dark rim, colour by regime
    oc = g.col(x)
    orow = g.row(radius)
    rpx = min(radius * s, _PX_LIMIT)
    try:
        rcol = REGIME_COLORS.get(int(regime_f), UNKNOWN_REGIME_COLOR)
    except (OverflowError, ValueError):
        rcol = UNKNOWN_REGIME_COLOR
    _fill_circle(img, oc, orow, rpx + 1.0, _OUTLINE)
    _fill_circle(img, oc, orow, rpx, rcol)

    # --- force arrow
    fmax = max(abs(force_x), abs(force_z))
    if fmax > 0.0:
        fx, fz = force_x / fmax, force_z / fmax
        nrm = math.hypot(fx, fz)
        fx, fz = fx / nrm, fz / nrm
        mag = fmax * nrm
        cap = ARROW_MAX_FRAC * min(width, height)
        length = ARROW_PX_PER_SCALE * (mag / force_scale)
        dc, dr = fx, -fz
        # keep the tip inside the world area (below the HUD, inside the frame)
        for d, p, lo_, hi_ in ((dc, oc, 2.0, width - 2.0), (dr, orow, top + 2.0, height - 2.0)):
            if d > 1e-12:
                cap = min(cap, max((hi_ - p) / d, 0.0))
            elif d < -1e-12:
                cap = min(cap, max((lo_ - p) / d, 0.0))
        capped = not length <= cap
        length = min(length, cap)
        if length >= ARROW_MIN_PX:
            acol = _ARROW_CAPPED if capped else _ARROW
            ec, er = oc + dc * length, orow + dr * length
            head = min(10.0, 0.45 * length)
            bc, br = ec - dc * head, er - dr * head
            pc, pr = -dr, dc
            sw = 1.25  # half shaft width (px)
            _fill_polygon(img, [(oc + pc * sw, orow + pr * sw), (bc + pc * sw, br + pr * sw),
                                (bc - pc * sw, br - pr * sw), (oc - pc * sw, orow - pr * sw)], acol)
            _fill_polygon(img, [(ec, er), (bc + pc * 0.55 * head, br + pr * 0.55 * head),
                                (bc - pc * 0.55 * head, br - pr * 0.55 * head)], acol)

    # --- HUD (redrawn on top): gauge, numbers, progress
    img[:g.hud_h] = _HUD_BG
    r0, r1, c0, c1 = gauge_rect(width, height)
    glen = c1 - c0
    _fill_rect(img, r0, r1, c0, c1, _GAUGE_BG)
    frac = min(max(normal_force / (1.5 * n_limit), 0.0), 1.0)
    over = normal_force > n_limit
    _fill_rect(img, r0, r1, c0, c0 + frac * glen, GAUGE_OVER_COLOR if over else GAUGE_OK_COLOR)
    mark = c0 + glen / 1.5
    _fill_rect(img, r0 - 2, r1 + 2, mark - 1, mark + 1, _GAUGE_MARK)

    k = 2 if g.hud_h >= 16 else 1
    trow = max(0, (g.hud_h - 5 * k) // 2)
    n_uN = min(max(normal_force * 1e6, -9999.99), 9999.99)
    _draw_text(img, f"{n_uN:.2f}uN", c1 + 8, trow, k, _TEXT)
    tt = min(max(t, -99999.99), 99999.99)
    ttxt = f"t={tt:.2f}s"
    _draw_text(img, ttxt, width - 8 - _text_width(ttxt, k), trow, k, _TEXT)
    if t_max is not None:
        pf = min(max(t / t_max, 0.0), 1.0)
        _fill_rect(img, g.hud_h - 2, g.hud_h, 0, pf * width, _PROGRESS)
    return img
