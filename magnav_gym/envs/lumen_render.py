"""Numpy top-down renderer of MagNav-Lumen (issue 23 item 8): pure drawing from values, no physics.

``render_lumen_frame`` returns a fresh RGB ``uint8`` array (height, width, 3); the same inputs give the same
array. It reuses the rasterisers of the side-view renderer (``envs/render.py``: convex polygons by scanlines
against pixel centres, discs as masks over their bounding box, 3x5 glyphs).

Layout (from above: x to the right, y up, **one scale for x and y**):

* A dark HUD strip at the top (``max(12, height // 12)`` px) with two load gauges -- the floor normal force
  N against ``n_limit`` (left) and the side-wall force N_side against ``side_limit`` (middle), each filling
  value / (1.5 limit) of its bar (clipped to [0, 1]) with a white mark at the limit, green below and red above
  it, its value in uN after it ("N=..", "Ns=..") -- the time "t=...s" (right) and, with ``t_max``, a progress
  bar along its lower edge.
* Below it the map. The camera is fixed for a lumen: it frames ``view`` = (x0, x1, y0, y1) (m), by default the
  lumen's centrelines' bounding box grown by w/2 + ``margin``, centred, at the largest scale that fits.

The lumen (cached per lumen, view and frame size, keyed by a hash of its arrays): tissue outside, fluid inside
(the union of discs of radius w/2 along every centreline, i.e. the union of the paths' channels), walls as a
~2 px line on its boundary, every centreline in ``CENTERLINE_COLOR`` and the target route over it, thicker, in
``TARGET_COLOR``. Over it, per frame: the magnet's footprint, the yawed square of side ``magnet_side`` centred
at (x_m, y_m) with edges along R_z(psi) x and R_z(psi) y, drawn as its outline (``MAGNET_COLOR``), its axis in
the tilt plane R_z(psi) x (``MAGNET_AXIS_COLOR``) and the other axis (``MAGNET_CROSS_COLOR``), and the tilt:
an arrow (``TILT_COLOR``) from its centre along the horizontal part of the magnetisation,
sin(theta) (cos psi, sin psi), of length |sin theta| magnet_side / 2 (where the north pole leans; none at
theta = 0); the reference point as a diamond (``REF_COLOR``); the MO as a disc of radius ``radius`` (at least
2 px) with a dark rim, coloured by regime (``REGIME_COLORS`` of render.py); the horizontal force on the MO as
an arrow from its centre, ``ARROW_PX_PER_SCALE`` px per ``force_scale`` N, capped at
``ARROW_MAX_FRAC * min(width, height)`` px and inside the map (magenta when capped; none under
``ARROW_MIN_PX``). A MO, magnet or reference whose centre lies outside the map is marked at the map's edge.

Non-finite inputs raise ``UserInputError`` (a ``ValueError``), as do non-positive sizes and limits, a view with
x0 >= x1 or y0 >= y1, lumen points that are not a finite (m, 2) array, and frames smaller than MIN_WIDTH x
MIN_HEIGHT. Any finite state values are accepted.
"""

from __future__ import annotations

import hashlib
import math
from typing import NamedTuple

import numpy as np

from ..params import UserInputError
from .render import (_ARROW, _ARROW_CAPPED, _GAUGE_BG, _GAUGE_MARK, _HUD_BG, _OUTLINE, _PROGRESS, _PX_LIMIT, _TEXT,
                     ARROW_MAX_FRAC, ARROW_MIN_PX, ARROW_PX_PER_SCALE, GAUGE_OK_COLOR, GAUGE_OVER_COLOR, MIN_HEIGHT,
                     MIN_WIDTH, REGIME_COLORS, UNKNOWN_REGIME_COLOR, _draw_text, _fill_circle, _fill_polygon,
                     _fill_rect, _px, _text_width)

__all__ = ["render_lumen_frame", "top_view", "gauge_rects", "TopView", "TISSUE_COLOR", "FLUID_COLOR", "WALL_COLOR",
           "CENTERLINE_COLOR", "TARGET_COLOR", "MAGNET_COLOR", "MAGNET_AXIS_COLOR", "MAGNET_CROSS_COLOR",
           "TILT_COLOR", "REF_COLOR", "REGIME_COLORS", "GAUGE_OK_COLOR", "GAUGE_OVER_COLOR"]

TISSUE_COLOR = (236, 222, 214)
FLUID_COLOR = (205, 228, 246)
WALL_COLOR = (70, 74, 82)
CENTERLINE_COLOR = (150, 160, 176)
TARGET_COLOR = (255, 165, 20)
MAGNET_COLOR = (25, 25, 70)
MAGNET_AXIS_COLOR = (40, 80, 215)
MAGNET_CROSS_COLOR = (130, 130, 150)
TILT_COLOR = (215, 40, 40)
REF_COLOR = (0, 150, 150)
MIN_MO_PX = 2.0  # the MO is drawn at least this radius (px), whatever the scale


class TopView(NamedTuple):
    """World (m) to pixel mapping: ``col = col0 + (x - cx) * scale``, ``row = row0 - (y - cy) * scale``."""

    cx: float
    cy: float
    scale: float  # px per m, x and y alike
    col0: float
    row0: float
    hud_h: int

    def col(self, x: float) -> float:
        return _px(self.col0, x - self.cx, self.scale)

    def row(self, y: float) -> float:
        return _px(self.row0, -(y - self.cy), self.scale)


def _hud_height(height: int) -> int:
    return max(12, height // 12)


def top_view(view, width: int = 640, height: int = 480) -> TopView:
    """The camera framing ``view`` = (x0, x1, y0, y1) (m) in the map below the HUD (exposed for tests)."""
    x0, x1, y0, y1 = view
    hud = _hud_height(height)
    scale = min(width / (x1 - x0), (height - hud) / (y1 - y0))
    return TopView(0.5 * (x0 + x1), 0.5 * (y0 + y1), scale, width / 2.0, hud + (height - hud) / 2.0, hud)


def gauge_rects(width: int, height: int) -> tuple[tuple[int, int, int, int], tuple[int, int, int, int]]:
    """(row0, row1, col0, col1) of the floor-load and the side-load gauge bars (half-open pixel ranges)."""
    hud = _hud_height(height)
    r0 = max(2, round(hud * 0.28))
    r1 = max(r0 + 2, hud - r0)
    glen = max(24, int(0.16 * width))
    c0 = 8
    c2 = c0 + glen + 8 + _text_width("N=0000.00uN", _text_scale(hud)) + 12
    return (r0, r1, c0, c0 + glen), (r0, r1, c2, c2 + glen)


def _text_scale(hud: int) -> int:
    return 2 if hud >= 16 else 1


# -------------------------------------------------------------------------------------------- checks
def _finite(name: str, v, positive: bool = False) -> float:
    """float(v), or a one-line UserInputError naming the argument (non-numeric, non-finite, or <= 0 when
    ``positive``)."""
    try:
        f = float(v)
    except (TypeError, ValueError):
        f = None
    problem = ("is not a number" if f is None else "is not finite" if not math.isfinite(f)
               else "must be > 0" if positive and f <= 0.0 else None)
    if problem:
        raise UserInputError(f"render_lumen_frame: {name} = {v!r} {problem}")
    return f


def _vector(name: str, v, sizes: tuple[int, ...], parts: str) -> list[float]:
    vals = list(np.asarray(v, dtype=object).ravel()) if np.ndim(v) else None
    if vals is None or len(vals) not in sizes:
        raise UserInputError(f"render_lumen_frame: {name} = {v!r}: give {parts}")
    return [_finite(f"{name}[{i}]", x) for i, x in enumerate(vals)]


def _lumen_arrays(lumen):
    """(points, path_start, half_width, target_points) of a LumenArrays (or lumen_plant.Lumen), checked."""
    try:
        pts = np.ascontiguousarray(lumen.points, dtype=np.float64)
        hw = float(lumen.half_width)
    except (AttributeError, TypeError, ValueError):
        raise UserInputError("render_lumen_frame: lumen must have points (m, 2) and half_width (a "
                             "lumen_geometry.LumenArrays, Lumen.arrays())") from None
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2 or not np.isfinite(pts).all():
        raise UserInputError(f"render_lumen_frame: lumen points must be a finite (m, 2) array, m >= 2 (got shape "
                             f"{pts.shape})")
    if not (math.isfinite(hw) and hw > 0):
        raise UserInputError(f"render_lumen_frame: lumen half_width = {hw!r} must be finite and > 0")
    ps = np.asarray(getattr(lumen, "path_start", (0, len(pts))), dtype=np.int64)
    tgt = np.ascontiguousarray(getattr(lumen, "target_points", pts), dtype=np.float64)
    if ps[0] != 0 or ps[-1] != len(pts) or np.any(np.diff(ps) < 2) or not np.isfinite(tgt).all():
        raise UserInputError("render_lumen_frame: lumen path_start / target_points are inconsistent with its "
                             "points")
    return pts, ps, hw, tgt


# ------------------------------------------------------------------------------------------- lumen layer
def _stamp(mask: np.ndarray, g: TopView, poly: np.ndarray, r_px: float) -> None:
    """Set the pixels whose centres lie within r_px of the polyline poly (n, 2) (m), exactly: per run of
    consecutive segments up to 64 px long, the distance of every pixel centre in the run's box (grown by r_px)
    to each of its segments."""
    h, w = mask.shape
    c = g.col0 + (poly[:, 0] - g.cx) * g.scale
    r = g.row0 - (poly[:, 1] - g.cy) * g.scale
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(c), np.diff(r)))])
    corners = np.array([[0.0, 0.0], [w, 0.0], [0.0, h], [w, h]])
    n, i = len(c) - 1, 0
    while i < n:
        j = min(n, max(i + 1, int(np.searchsorted(cum, cum[i] + 64.0, side="right")) - 1))
        cs, rs = c[i:j + 1], r[i:j + 1]
        if np.max(np.hypot(corners[:, 0] - cs[0], corners[:, 1] - rs[0])) <= r_px:
            mask[:] = True  # the whole frame is within r_px of this point
            return
        c0, c1 = max(math.floor(cs.min() - r_px - 1), 0), min(math.ceil(cs.max() + r_px + 1), w)
        r0, r1 = max(math.floor(rs.min() - r_px - 1), 0), min(math.ceil(rs.max() + r_px + 1), h)
        if c0 < c1 and r0 < r1:
            ax, ay = cs[:-1, None, None], rs[:-1, None, None]
            dx, dy = np.diff(cs)[:, None, None], np.diff(rs)[:, None, None]
            px = np.arange(c0, c1, dtype=np.float64)[None, None, :] + 0.5 - ax
            py = np.arange(r0, r1, dtype=np.float64)[None, :, None] + 0.5 - ay
            L2 = np.maximum(dx * dx + dy * dy, 1e-300)
            u = np.clip((px * dx + py * dy) / L2, 0.0, 1.0)
            near = ((px - u * dx) ** 2 + (py - u * dy) ** 2 <= r_px * r_px).any(axis=0)
            mask[r0:r1, c0:c1] |= near
        i = j


_LAYERS: dict = {}  # (hash of the lumen's arrays, frame, view) -> read-only lumen layer; the last 8 kept


def _lumen_layer(width, height, g, hw, pts, ps, tgt):
    key = (hashlib.blake2b(pts.tobytes() + ps.tobytes() + tgt.tobytes(), digest_size=16).digest(), width,
           height, g, hw)
    img = _LAYERS.pop(key, None)
    if img is None:
        img = _draw_lumen_layer(width, height, g, hw, pts, ps, tgt)
        while len(_LAYERS) >= 8:
            _LAYERS.pop(next(iter(_LAYERS)))
    _LAYERS[key] = img
    return img


def _draw_lumen_layer(width, height, g, hw, pts, ps, tgt):
    img = np.empty((height, width, 3), dtype=np.uint8)
    img[:] = TISSUE_COLOR
    paths = [pts[ps[k]:ps[k + 1]] for k in range(len(ps) - 1)]
    fluid = np.zeros((height, width), dtype=bool)
    for p in paths:
        _stamp(fluid, g, p, hw * g.scale)
    img[fluid] = FLUID_COLOR
    inner = fluid.copy()  # eroded by one pixel (4-neighbours); the wall straddles the boundary
    inner[1:] &= fluid[:-1]
    inner[:-1] &= fluid[1:]
    inner[:, 1:] &= fluid[:, :-1]
    inner[:, :-1] &= fluid[:, 1:]
    grown = fluid.copy()
    grown[1:] |= fluid[:-1]
    grown[:-1] |= fluid[1:]
    grown[:, 1:] |= fluid[:, :-1]
    grown[:, :-1] |= fluid[:, 1:]
    img[grown & ~inner] = WALL_COLOR
    line = np.zeros((height, width), dtype=bool)
    for p in paths:
        _stamp(line, g, p, 0.8)
    img[line] = CENTERLINE_COLOR
    line[:] = False
    _stamp(line, g, tgt, 1.4)
    img[line] = TARGET_COLOR
    img[:g.hud_h] = _HUD_BG
    img.setflags(write=False)
    return img


# ----------------------------------------------------------------------------------------------- shapes
def _bar(img, a, b, half_px: float, color) -> None:
    """A straight bar between pixel points a and b, half_px wide on each side."""
    dc, dr = b[0] - a[0], b[1] - a[1]
    n = math.hypot(dc, dr)
    if n < 1e-9:
        return
    pc, pr = -dr / n * half_px, dc / n * half_px
    _fill_polygon(img, [(a[0] + pc, a[1] + pr), (b[0] + pc, b[1] + pr), (b[0] - pc, b[1] - pr),
                        (a[0] - pc, a[1] - pr)], color)


def _arrow(img, start, d, length: float, color, half_px: float = 1.25) -> None:
    """An arrow from start along the unit pixel direction d, length px (head included)."""
    tip = (start[0] + d[0] * length, start[1] + d[1] * length)
    head = min(10.0, 0.45 * length)
    base = (tip[0] - d[0] * head, tip[1] - d[1] * head)
    _bar(img, start, base, half_px, color)
    pc, pr = -d[1] * 0.55 * head, d[0] * 0.55 * head
    _fill_polygon(img, [tip, (base[0] + pc, base[1] + pr), (base[0] - pc, base[1] - pr)], color)


def _room(p: float, d: float, lo: float, hi: float) -> float:
    """How far from p along the direction component d one can go before leaving [lo, hi] (px)."""
    if abs(d) <= 1e-12:
        return math.inf
    return max(((hi if d > 0 else lo) - p) / d, 0.0)


def _edge_marker(img, c: float, r: float, top: float, color) -> None:
    """A marker at the map's edge toward (c, r), for a centre outside the map."""
    h, w = img.shape[:2]
    ec, er = min(max(c, 7.0), w - 7.0), min(max(r, top + 7.0), h - 7.0)
    _fill_rect(img, er - 5, er + 5, ec - 5, ec + 5, _OUTLINE)
    _fill_rect(img, er - 3, er + 3, ec - 3, ec + 3, color)


def _gauge(img, rect, value: float, limit: float) -> None:
    r0, r1, c0, c1 = rect
    glen = c1 - c0
    _fill_rect(img, r0, r1, c0, c1, _GAUGE_BG)
    frac = min(max(value / (1.5 * limit), 0.0), 1.0)
    _fill_rect(img, r0, r1, c0, c0 + frac * glen, GAUGE_OVER_COLOR if value > limit else GAUGE_OK_COLOR)
    mark = c0 + glen / 1.5
    _fill_rect(img, r0 - 2, r1 + 2, mark - 1, mark + 1, _GAUGE_MARK)


# ---------------------------------------------------------------------------------------------- render
def render_lumen_frame(*, lumen, mo_xy, magnet, force, normal_force, side_force, ref_xy, n_limit=3e-6,
                       side_limit=3e-6, force_scale=1e-6, radius=1e-3, magnet_side=0.02, regime=0, t=0.0,
                       t_max=None, view=None, margin=0.012, width=640, height=480) -> np.ndarray:
    """Top view of the lumen, MO, magnet footprint and tilt, reference, force and load gauges.

    Args (SI units):
        lumen: a ``lumen_geometry.LumenArrays`` (points, path_start, half_width, target_points; a
            ``lumen_plant.Lumen``, one centreline, works too).
        mo_xy: MO centre (x, y) (m). magnet: (x_m, y_m, psi, theta) (m, m, rad, rad).
        force: force on the MO (F_x, F_y) or (F_x, F_y, F_z) (N); its horizontal part is drawn.
        normal_force, side_force: floor load N and side-wall load N_side (N), gauged against n_limit and
            side_limit (N).
        ref_xy: reference point (x, y) (m).
        force_scale: N per 40 px of arrow. radius, magnet_side: MO radius and magnet edge (m).
        regime: 0 rest, 1 slide, 2 roll, 3 roll_slip (MO colour). t: time (s); t_max: episode length (s)
            for a progress bar. view: (x0, x1, y0, y1) (m) to frame, default the lumen grown by w/2 + margin.
        width, height: frame size (px).

    Returns:
        ``np.ndarray`` (height, width, 3), uint8, RGB, fresh and writable.
    """
    pts, ps, hw, tgt = _lumen_arrays(lumen)
    x, y = _vector("mo_xy", mo_xy, (2,), "(x, y) in metres")
    x_m, y_m, psi, theta = _vector("magnet", magnet, (4,), "(x_m, y_m, psi, theta) in m, m, rad, rad")
    fx, fy = _vector("force", force, (2, 3), "(F_x, F_y) or (F_x, F_y, F_z) in newtons")[:2]
    xr, yr = _vector("ref_xy", ref_xy, (2,), "(x, y) in metres")
    normal_force = _finite("normal_force", normal_force)
    side_force = _finite("side_force", side_force)
    n_limit = _finite("n_limit", n_limit, positive=True)
    side_limit = _finite("side_limit", side_limit, positive=True)
    force_scale = _finite("force_scale", force_scale, positive=True)
    radius = _finite("radius", radius, positive=True)
    magnet_side = _finite("magnet_side", magnet_side, positive=True)
    margin = _finite("margin", margin)
    regime_f = _finite("regime", regime)
    t = _finite("t", t)
    if t_max is not None:
        t_max = _finite("t_max", t_max, positive=True)
    if isinstance(width, bool) or isinstance(height, bool) or int(width) != width or int(height) != height:
        raise UserInputError(f"render_lumen_frame: width, height = {width!r}, {height!r} must be integers")
    width, height = int(width), int(height)
    if width < MIN_WIDTH or height < MIN_HEIGHT:
        raise UserInputError(f"render_lumen_frame: frame {width}x{height} is smaller than {MIN_WIDTH}x{MIN_HEIGHT}")
    if view is None:
        if margin < 0:
            raise UserInputError(f"render_lumen_frame: margin = {margin!r} m must be >= 0")
        grow = hw + margin
        lo, hi = pts.min(axis=0) - grow, pts.max(axis=0) + grow
        view = (lo[0], hi[0], lo[1], hi[1])
    else:
        view = _vector("view", view, (4,), "(x0, x1, y0, y1) in metres")
        if not (view[0] < view[1] and view[2] < view[3]):
            raise UserInputError(f"render_lumen_frame: view = {view}: need x0 < x1 and y0 < y1 (metres)")
    g = top_view(tuple(float(v) for v in view), width, height)
    if not (math.isfinite(g.scale) and g.scale > 0):
        raise UserInputError(f"render_lumen_frame: view = {view} cannot be framed (its extent is not finite)")
    img = _lumen_layer(width, height, g, hw, pts, ps, tgt).copy()
    top = float(g.hud_h)

    def inside(c, r):
        return 0.0 <= c < width and top <= r < height

    # --- magnet footprint: yawed square outline, its axes, the tilt arrow
    mc, mr = g.col(x_m), g.row(y_m)
    cp, sp = math.cos(psi), math.sin(psi)
    eu, ev = (cp, -sp), (-sp, -cp)  # pixel directions of R_z(psi) x and R_z(psi) y (rows grow downwards)
    hs = min(0.5 * magnet_side * g.scale, _PX_LIMIT)
    if hs >= 1.0:
        corners = [(mc + hs * (a * eu[0] + b * ev[0]), mr + hs * (a * eu[1] + b * ev[1]))
                   for a, b in ((1, 1), (-1, 1), (-1, -1), (1, -1))]
        _bar(img, (mc - hs * ev[0], mr - hs * ev[1]), (mc + hs * ev[0], mr + hs * ev[1]), 0.75, MAGNET_CROSS_COLOR)
        _bar(img, (mc - hs * eu[0], mr - hs * eu[1]), (mc + hs * eu[0], mr + hs * eu[1]), 1.0, MAGNET_AXIS_COLOR)
        for q in range(4):
            _bar(img, corners[q], corners[(q + 1) % 4], 1.0, MAGNET_COLOR)
        tilt = math.sin(theta)
        if abs(tilt) * hs >= 2.0:
            sg = 1.0 if tilt > 0 else -1.0
            _arrow(img, (mc, mr), (sg * eu[0], sg * eu[1]), abs(tilt) * hs, TILT_COLOR, 1.5)
    if not inside(mc, mr):
        _edge_marker(img, mc, mr, top, MAGNET_AXIS_COLOR)

    # --- reference point: a diamond
    rc, rr = g.col(xr), g.row(yr)
    if inside(rc, rr):
        _fill_polygon(img, [(rc, rr - 5), (rc + 5, rr), (rc, rr + 5), (rc - 5, rr)], REF_COLOR)
    else:
        _edge_marker(img, rc, rr, top, REF_COLOR)

    # --- MO: disc with a dark rim, colour by regime
    oc, orow = g.col(x), g.row(y)
    rpx = min(max(radius * g.scale, MIN_MO_PX), _PX_LIMIT)
    try:
        rcol = REGIME_COLORS.get(int(regime_f), UNKNOWN_REGIME_COLOR)
    except (OverflowError, ValueError):
        rcol = UNKNOWN_REGIME_COLOR
    if inside(oc, orow):
        _fill_circle(img, oc, orow, rpx + 1.0, _OUTLINE)
        _fill_circle(img, oc, orow, rpx, rcol)
    else:
        _edge_marker(img, oc, orow, top, rcol)

    # --- horizontal force arrow from the MO centre
    fmax = max(abs(fx), abs(fy))
    if fmax > 0.0 and inside(oc, orow):
        ux, uy = fx / fmax, fy / fmax
        nrm = math.hypot(ux, uy)
        d = (ux / nrm, -uy / nrm)
        length = ARROW_PX_PER_SCALE * (fmax * nrm / force_scale)
        cap = min(ARROW_MAX_FRAC * min(width, height), _room(oc, d[0], 2.0, width - 2.0),
                  _room(orow, d[1], top + 2.0, height - 2.0))  # the tip stays in the map
        capped = not length <= cap
        length = min(length, cap)
        if length >= ARROW_MIN_PX:
            _arrow(img, (oc, orow), d, length, _ARROW_CAPPED if capped else _ARROW)

    # --- HUD (redrawn on top): two gauges with their values, time, progress
    img[:g.hud_h] = _HUD_BG
    k = _text_scale(g.hud_h)
    trow = max(0, (g.hud_h - 5 * k) // 2)
    for rect, value, limit, label in zip(gauge_rects(width, height), (normal_force, side_force),
                                         (n_limit, side_limit), ("N", "Ns")):
        _gauge(img, rect, value, limit)
        _draw_text(img, f"{label}={min(max(value * 1e6, -999.99), 9999.99):.2f}uN", rect[3] + 8, trow, k, _TEXT)
    ttxt = f"t={min(max(t, -99999.99), 99999.99):.2f}s"
    _draw_text(img, ttxt, width - 8 - _text_width(ttxt, k), trow, k, _TEXT)
    if t_max is not None:
        _fill_rect(img, g.hud_h - 2, g.hud_h, 0, min(max(t / t_max, 0.0), 1.0) * width, _PROGRESS)
    return img
