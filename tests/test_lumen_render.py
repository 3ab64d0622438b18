"""Tests for the top-down renderer of MagNav-Lumen, magnav_gym/envs/lumen_render.py."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from magnav_gym.envs import lumen_render as R
from magnav_gym.physics import lumen_geometry as G

CONFIGS = Path(__file__).resolve().parent.parent / "configs" / "lumens"
STRAIGHT = G.Lumen(centerline=((-0.04, 0.0), (0.04, 0.0)), width=4e-3).arrays()
Y_BRANCH = G.load_lumen(CONFIGS / "y_junction.yaml").arrays()
VIEW = (-0.05, 0.05, -0.0325, 0.0325)  # 640 x 480 with a 40 px HUD: 6.4 px/mm, the view centred on the origin
BASE = dict(lumen=STRAIGHT, mo_xy=(0.0, 0.0), magnet=(0.0, 0.0, 0.0, 0.0), force=(0.0, 0.0), normal_force=1e-6,
            side_force=0.0, ref_xy=(0.01, 0.0), view=VIEW)


def frame(**kw):
    return R.render_lumen_frame(**{**BASE, **kw})


def geometry(**kw):
    return R.top_view(kw.get("view", VIEW), kw.get("width", 640), kw.get("height", 480))


def color_mask(img, color):
    return np.all(img == np.asarray(color, dtype=np.uint8), axis=-1)


def centroid(mask):
    rows, cols = np.nonzero(mask)
    assert rows.size > 0
    return rows.mean(), cols.mean()


def test_shape_dtype_fresh_and_deterministic():
    img = frame()
    assert img.shape == (480, 640, 3) and img.dtype == np.uint8 and img.flags.writeable
    img[:] = 0  # must not corrupt the cached lumen layer
    again = frame()
    assert again.any() and np.array_equal(again, frame()) and again is not frame()
    small = frame(width=200, height=120)
    assert small.shape == (120, 200, 3)


def test_scale_is_one_for_x_and_y():
    g = geometry()
    assert g.scale == pytest.approx(6400.0)
    assert g.col(0.01) - g.col(0.0) == pytest.approx(64.0)
    assert g.row(0.01) - g.row(0.0) == pytest.approx(-64.0)  # y up


@pytest.mark.parametrize("regime", [0, 1, 2, 3])
@pytest.mark.parametrize("xy", [(0.0, 0.0), (0.012, -0.0011), (-0.03, 0.0015)])
def test_mo_colour_at_expected_pixel(regime, xy):
    img = frame(mo_xy=xy, regime=regime, ref_xy=(0.04, 0.02))
    g = geometry()
    color = R.REGIME_COLORS[regime]
    mask = color_mask(img, color)
    assert tuple(img[int(g.row(xy[1])), int(g.col(xy[0]))]) == color
    r, c = centroid(mask)
    assert abs(r - g.row(xy[1])) < 1.0 and abs(c - g.col(xy[0])) < 1.0
    assert mask.sum() == pytest.approx(math.pi * 6.4**2, rel=0.2)  # 1 mm radius at 6.4 px/mm


def test_lumen_fluid_walls_and_tissue():
    img = frame(mo_xy=(0.03, 0.0), magnet=(0.03, 0.0, 0.0, 0.0))
    g = geometry()
    col = int(g.col(-0.01))
    column = img[:, col]
    walls = np.flatnonzero(color_mask(column[None], R.WALL_COLOR)[0])
    # the walls straddle y = +-2 mm (12.8 px each side of the centreline)
    top, bottom = walls[walls < g.row(0.0)], walls[walls > g.row(0.0)]
    assert abs(top.mean() + 0.5 - g.row(0.002)) < 1.0 and abs(bottom.mean() + 0.5 - g.row(-0.002)) < 1.0
    assert tuple(column[int(g.row(0.001))]) == R.FLUID_COLOR
    assert tuple(column[int(g.row(0.004))]) == R.TISSUE_COLOR
    assert tuple(column[int(g.row(0.0))]) == R.TARGET_COLOR  # the route, a single path here


@pytest.mark.parametrize("target", ["right", "main"])
def test_target_route_is_highlighted(target):
    a = dataclasses.replace(G.load_lumen(CONFIGS / "y_junction.yaml"), target=target).arrays()
    view = (-0.035, 0.045, -0.03, 0.03)
    img = frame(lumen=a, view=view, mo_xy=(-0.02, 0.0), magnet=(-0.02, 0.0, 0.0, 0.0), ref_xy=(-0.025, 0.0))
    g = geometry(view=view)
    branch = a.path(1)[0][-40]  # a centreline point of each daughter
    main = a.path(0)[0][-40]
    on = lambda p: tuple(img[int(g.row(p[1])), int(g.col(p[0]))])  # noqa: E731
    hi, lo = (branch, main) if target == "right" else (main, branch)
    assert on(hi) == R.TARGET_COLOR and on(lo) == R.CENTERLINE_COLOR


def magnet_mask(img):
    return color_mask(img, R.MAGNET_COLOR)


def test_magnet_footprint_moves_with_x_m_and_y_m():
    g = geometry()
    for x_m, y_m in ((-0.01, 0.004), (0.015, -0.006)):
        img = frame(magnet=(x_m, y_m, 0.0, 0.0), mo_xy=(0.035, 0.0), ref_xy=(0.04, 0.0))
        r, c = centroid(magnet_mask(img))
        assert abs(c - g.col(x_m)) < 1.0 and abs(r - g.row(y_m)) < 1.0
        rows, cols = np.nonzero(magnet_mask(img))
        assert cols.max() - cols.min() == pytest.approx(0.02 * 6400, abs=3)  # a 20 mm square
        assert rows.max() - rows.min() == pytest.approx(0.02 * 6400, abs=3)


@pytest.mark.parametrize("psi", [0.3, math.pi / 4, -1.2, 2.5])
def test_magnet_footprint_turns_with_psi(psi):
    g = geometry()
    img = frame(magnet=(0.005, 0.0, psi, 0.0))
    rows, cols = np.nonzero(magnet_mask(img))
    ext = 0.02 * 6400 * (abs(math.cos(psi)) + abs(math.sin(psi)))  # bounding box of the turned square
    assert cols.max() - cols.min() == pytest.approx(ext, abs=3)
    assert rows.max() - rows.min() == pytest.approx(ext, abs=3)
    # the tilt-plane axis lies along (cos psi, sin psi): its pixels' principal direction (y up)
    ar, ac = np.nonzero(color_mask(img, R.MAGNET_AXIS_COLOR))
    X = np.stack([ac - ac.mean(), -(ar - ar.mean())])
    w, v = np.linalg.eigh(X @ X.T)
    d = v[:, np.argmax(w)]
    assert abs(abs(d @ [math.cos(psi), math.sin(psi)]) - 1.0) < 1e-3
    assert abs(centroid(magnet_mask(img))[1] - g.col(0.005)) < 1.0


@pytest.mark.parametrize("psi", [0.0, 1.0, -2.4])
def test_tilt_arrow_points_where_the_north_pole_leans(psi):
    g = geometry()
    assert not color_mask(frame(magnet=(0.0, 0.01, psi, 0.0)), R.TILT_COLOR).any()
    u = np.array([math.cos(psi), math.sin(psi)])
    sizes = []
    for theta in (0.4, -0.4, 1.2):
        img = frame(magnet=(0.0, 0.01, psi, theta))
        mask = color_mask(img, R.TILT_COLOR)
        r, c = centroid(mask)
        off = np.array([c - g.col(0.0), -(r - g.row(0.01))])
        assert np.sign(off @ u) == np.sign(theta)
        assert abs(off @ np.array([-u[1], u[0]])) < 1.5
        sizes.append(mask.sum())
    assert sizes[0] == pytest.approx(sizes[1], rel=0.1) and sizes[2] > 1.5 * sizes[0]  # length |sin theta| a/2


def test_reference_marker_where_expected():
    g = geometry()
    img = frame(ref_xy=(-0.02, 0.001))
    r, c = centroid(color_mask(img, R.REF_COLOR))
    assert abs(r - g.row(0.001)) < 1.0 and abs(c - g.col(-0.02)) < 1.0


def test_force_arrow_direction_and_zero_force():
    g = geometry()
    none = frame(mo_xy=(0.0, 0.0005))
    for f, d in (((1e-6, 0.0), (1, 0)), ((0.0, 1e-6), (0, 1)), ((-1e-6, -1e-6), (-1, -1))):
        img = frame(mo_xy=(0.0, 0.0005), force=f)
        rows, cols = np.nonzero(np.any(img != none, axis=-1))
        far = np.argmax((cols - g.col(0.0)) * d[0] - (rows - g.row(0.0005)) * d[1])
        tip = np.array([cols[far] - g.col(0.0), -(rows[far] - g.row(0.0005))])
        want = R.ARROW_PX_PER_SCALE * np.hypot(*f) / 1e-6
        assert np.hypot(*tip) == pytest.approx(want, abs=2.5)
        assert tip @ np.array(d) / np.hypot(*d) == pytest.approx(np.hypot(*tip), rel=0.05)
    assert np.array_equal(none, frame(mo_xy=(0.0, 0.0005), force=(1e-12, 0.0, 5e-6)))  # vertical part not drawn
    assert color_mask(frame(force=(1e-3, 0.0)), R._ARROW_CAPPED).any()


def test_gauges_turn_red_above_their_own_limits():
    (a0, a1, b0, b1), (c0, c1, d0, d1) = R.gauge_rects(640, 480)
    assert b1 < d0
    img = frame(normal_force=1.1e-6, n_limit=1e-6, side_force=0.5e-6, side_limit=1e-6)
    floor, side = img[a0:a1, b0:b1], img[c0:c1, d0:d1]
    assert color_mask(floor, R.GAUGE_OVER_COLOR).any() and not color_mask(floor, R.GAUGE_OK_COLOR).any()
    assert color_mask(side, R.GAUGE_OK_COLOR).any() and not color_mask(side, R.GAUGE_OVER_COLOR).any()
    row = frame(side_force=0.75e-6, side_limit=1e-6)[(c0 + c1) // 2, d0:d1]
    assert color_mask(row[None], R.GAUGE_OK_COLOR).sum() == pytest.approx(0.5 * (d1 - d0), abs=2)


BAD_INPUTS = [dict(mo_xy=(math.nan, 0.0)), dict(mo_xy=(0.0, math.inf)), dict(magnet=(0.0, 0.0, math.nan, 0.0)),
              dict(magnet=(0.0, 0.0, 0.0, -math.inf)), dict(magnet=(math.inf, 0.0, 0.0, 0.0)),
              dict(force=(math.nan, 0.0)), dict(force=(0.0, 0.0, math.inf)), dict(ref_xy=(0.0, math.nan)),
              dict(normal_force=math.nan), dict(side_force=math.inf), dict(t=math.nan), dict(regime=math.nan),
              dict(radius=math.inf), dict(view=(-0.01, math.inf, -0.01, 0.01))]


@pytest.mark.parametrize("kw", BAD_INPUTS)
def test_non_finite_input_is_refused(kw):
    with pytest.raises(ValueError, match="not finite"):
        frame(**kw)


def test_non_finite_lumen_is_refused():
    pts = STRAIGHT.points.copy()
    pts[3, 1] = math.nan
    with pytest.raises(ValueError, match="finite"):
        frame(lumen=STRAIGHT._replace(points=pts))


@pytest.mark.parametrize("kw", [dict(n_limit=0.0), dict(side_limit=-1e-6), dict(force_scale=0.0),
                                dict(magnet_side=0.0), dict(width=10), dict(height=100.5), dict(t_max=0.0),
                                dict(view=(0.01, 0.0, -0.01, 0.01)), dict(mo_xy=(0.0, 0.0, 0.0)),
                                dict(magnet=(0.0, 0.0, 0.0)), dict(lumen=G.Lumen()), dict(margin=-1.0, view=None)])
def test_invalid_configuration_is_refused(kw):
    with pytest.raises(ValueError):
        frame(**kw)


@pytest.mark.parametrize("kw", [
    dict(mo_xy=(1e308, -1e308), magnet=(-1e308, 1e308, 1e6, -1e6), ref_xy=(1.7e308, 0.0)),
    dict(force=(1.7e308, -1.7e308), normal_force=1.7e308, side_force=-1.7e308),
    dict(force=(1e-300, 0.0), force_scale=1e-300), dict(regime=1e300, t=-1e300, t_max=5.0),
    dict(magnet_side=1e300, radius=1e300), dict(view=(-1e-9, 1e-9, -1e-9, 1e-9)), dict(view=(-1e3, 1e3, -1, 1)),
    dict(width=64, height=48), dict(view=None, lumen=Y_BRANCH),
])
def test_any_finite_input_renders(kw):
    img = frame(**kw)
    assert img.shape[-1] == 3 and img.dtype == np.uint8


def test_items_outside_the_map_leave_edge_markers():
    img = frame(mo_xy=(0.3, 0.0), magnet=(-0.2, 0.1, 0.0, 0.5), ref_xy=(0.0, -0.5), regime=3)
    assert color_mask(img, R.REGIME_COLORS[3]).any()
    assert color_mask(img, R.MAGNET_AXIS_COLOR).any()
    rows, _ = np.nonzero(color_mask(img, R.REF_COLOR))
    assert rows.min() > 440  # at the bottom edge


def test_default_view_frames_the_whole_lumen():
    img = frame(view=None, lumen=Y_BRANCH, mo_xy=(-0.02, 0.0), magnet=(-0.02, 0.0, 0.0, 0.0), ref_xy=(0.0, 0.0))
    fluid = color_mask(img, R.FLUID_COLOR) | color_mask(img, R.WALL_COLOR)
    rows, cols = np.nonzero(fluid)
    # the lumen spans the frame's width less the margins (12 mm each side) on the larger dimension's scale
    assert cols.min() > 0 and cols.max() < 639 and rows.min() > R._hud_height(480)
    span = Y_BRANCH.points[:, 0].max() - Y_BRANCH.points[:, 0].min() + 4e-3
    g = R.top_view((Y_BRANCH.points[:, 0].min() - 0.014, Y_BRANCH.points[:, 0].max() + 0.014,
                    Y_BRANCH.points[:, 1].min() - 0.014, Y_BRANCH.points[:, 1].max() + 0.014))
    assert cols.max() - cols.min() == pytest.approx(span * g.scale, abs=3)


def test_a_plant_lumen_renders_as_its_single_route():
    from magnav_gym.physics.lumen_plant import straight_lumen

    lumen = straight_lumen(0.06, 4e-3, start=(-0.03, 0.0))
    img = frame(lumen=lumen)
    g = geometry()
    assert tuple(img[int(g.row(0.0)), int(g.col(-0.02))]) == R.TARGET_COLOR
    assert not color_mask(img, R.CENTERLINE_COLOR).any()  # one path, and it is the route
    assert tuple(img[int(g.row(0.001)), int(g.col(-0.02))]) == R.FLUID_COLOR
