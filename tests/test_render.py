"""Tests for the numpy side-view renderer magnav_gym/envs/render.py."""

from __future__ import annotations

import importlib.util
import math
import pathlib
import time

import numpy as np
import pytest

try:
    from magnav_gym.envs import render
except Exception:  # the envs package may be mid-edit elsewhere; the renderer itself has no project deps
    _path = pathlib.Path(__file__).resolve().parents[1] / "magnav_gym" / "envs" / "render.py"
    _spec = importlib.util.spec_from_file_location("_magnav_render_under_test", _path)
    render = importlib.util.module_from_spec(_spec)
    _spec.loader.exec_module(render)

BASE = dict(x=0.0, x_m=0.0, theta_m=0.0, x_ref=0.01, normal_force=1e-6, force_x=0.0, force_z=0.0)


def frame(**kw):
    return render.render_frame(**{**BASE, **kw})


def color_mask(img, color):
    return np.all(img == np.asarray(color, dtype=np.uint8), axis=-1)


def magnet_mask(img):
    return color_mask(img, render.NORTH_COLOR) | color_mask(img, render.SOUTH_COLOR)


def centroid(mask):
    rows, cols = np.nonzero(mask)
    assert rows.size > 0
    return rows.mean(), cols.mean()


def test_shape_dtype_and_fresh_array():
    img = frame()
    assert img.shape == (360, 640, 3)
    assert img.dtype == np.uint8
    assert img.flags.writeable
    img[:] = 0  # must not corrupt any cache
    assert frame().any()
    small = frame(width=200, height=120)
    assert small.shape == (120, 200, 3) and small.dtype == np.uint8


@pytest.mark.parametrize("regime", [0, 1, 2, 3])
@pytest.mark.parametrize("x, x_m", [(0.0, 0.0), (0.01, -0.012), (-0.02, 0.005)])
def test_mo_colour_at_expected_pixel(regime, x, x_m):
    img = frame(x=x, x_m=x_m, regime=regime)
    g = render.view_geometry(x=x, x_m=x_m)
    col, row = g.col(x), g.row(1e-3)
    color = render.REGIME_COLORS[regime]
    assert tuple(img[int(row), int(col)]) == color
    # the disc has the right size: radius 1 mm = 8 px at the default scale
    r, c = centroid(color_mask(img, color))
    assert abs(r - row) < 1.0 and abs(c - col) < 1.0
    assert color_mask(img, color).sum() == pytest.approx(math.pi * 8.0**2, rel=0.15)


def test_regime_colours_distinct():
    colours = [render.REGIME_COLORS[k] for k in range(4)]
    assert len(set(colours)) == 4


def test_moving_magnet_moves_its_pixels():
    img_a = frame(x_m=-0.005)
    img_b = frame(x_m=0.010)
    assert not np.array_equal(magnet_mask(img_a), magnet_mask(img_b))
    for x_m, img in ((-0.005, img_a), (0.010, img_b)):
        g = render.view_geometry(x=0.0, x_m=x_m)
        r, c = centroid(magnet_mask(img))
        assert abs(c - g.col(x_m)) < 1.5
        assert abs(r - g.row(1e-3 - 0.0225)) < 1.5
    # relative to the MO (the camera follows the midpoint), the magnet moved 15 mm = 120 px
    mo = render.REGIME_COLORS[0]
    rel_a = centroid(magnet_mask(img_a))[1] - centroid(color_mask(img_a, mo))[1]
    rel_b = centroid(magnet_mask(img_b))[1] - centroid(color_mask(img_b, mo))[1]
    assert rel_b - rel_a == pytest.approx(0.015 * 8000, abs=2.0)


def test_tilt_changes_magnet_mask_and_follows_convention():
    flat = frame(theta_m=0.0)
    tilted = frame(theta_m=0.4)
    assert not np.array_equal(magnet_mask(flat), magnet_mask(tilted))
    # untilted: north half on top (toward the MO), square of side 20 mm = 160 px
    rn, cn = centroid(color_mask(flat, render.NORTH_COLOR))
    rs, cs = centroid(color_mask(flat, render.SOUTH_COLOR))
    assert rn < rs and abs(cn - cs) < 1.0
    assert magnet_mask(flat).sum() == pytest.approx(160 * 160, rel=0.03)
    # theta > 0: the north pole turns toward +x
    for theta in (0.4, math.pi / 2):
        img = frame(theta_m=theta)
        _, cn = centroid(color_mask(img, render.NORTH_COLOR))
        _, cs = centroid(color_mask(img, render.SOUTH_COLOR))
        assert cn > cs
    img = frame(theta_m=-0.4)
    assert centroid(color_mask(img, render.NORTH_COLOR))[1] < centroid(color_mask(img, render.SOUTH_COLOR))[1]
    # area is preserved by the rotation
    assert magnet_mask(tilted).sum() == pytest.approx(160 * 160, rel=0.03)


def test_gauge_turns_red_above_limit():
    r0, r1, c0, c1 = render.gauge_rect(640, 360)
    n_limit = 3e-6
    below = frame(normal_force=0.9 * n_limit, n_limit=n_limit)[r0:r1, c0:c1]
    above = frame(normal_force=1.1 * n_limit, n_limit=n_limit)[r0:r1, c0:c1]
    assert not color_mask(below, render.GAUGE_OVER_COLOR).any()
    assert color_mask(below, render.GAUGE_OK_COLOR).any()
    assert color_mask(above, render.GAUGE_OVER_COLOR).any()
    assert not color_mask(above, render.GAUGE_OK_COLOR).any()
    # fill fraction = N / (1.5 n_limit), clipped
    row = frame(normal_force=0.75 * n_limit, n_limit=n_limit)[(r0 + r1) // 2, c0:c1]
    filled = color_mask(row[None], render.GAUGE_OK_COLOR).sum()
    assert filled == pytest.approx(0.5 * (c1 - c0), abs=2)
    full = frame(normal_force=100 * n_limit, n_limit=n_limit)[(r0 + r1) // 2, c0:c1]
    assert color_mask(full[None], render.GAUGE_OVER_COLOR).sum() >= (c1 - c0) - 3  # minus the n_limit mark
    empty = frame(normal_force=-1e-6)[r0:r1, c0:c1]
    assert not (color_mask(empty, render.GAUGE_OK_COLOR) | color_mask(empty, render.GAUGE_OVER_COLOR)).any()


@pytest.mark.parametrize("name", ["x", "x_m", "theta_m", "x_ref", "normal_force", "force_x", "force_z",
                                  "n_limit", "force_scale", "radius", "magnet_side", "depth",
                                  "view_half_width", "regime", "t"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_raises(name, bad):
    with pytest.raises(ValueError):
        frame(**{name: bad})


@pytest.mark.parametrize("kw", [dict(n_limit=0.0), dict(force_scale=-1.0), dict(radius=0.0),
                                dict(width=10), dict(height=10.5), dict(t_max=0.0)])
def test_invalid_configuration_raises(kw):
    with pytest.raises(ValueError):
        frame(**kw)


def test_deterministic():
    kw = dict(x=0.003, x_m=-0.004, theta_m=0.3, x_ref=0.02, normal_force=2e-6, force_x=1.2e-6,
              force_z=-0.5e-6, regime=2, t=1.5, t_max=10.0)
    a = render.render_frame(**kw)
    b = render.render_frame(**kw)
    assert a is not b
    assert np.array_equal(a, b)


def test_force_arrow_direction_and_zero_force():
    none = frame(force_x=0.0, force_z=0.0)
    right = frame(force_x=1e-6, force_z=0.0)
    g = render.view_geometry(x=0.0, x_m=0.0)
    diff = np.any(none != right, axis=-1)
    rows, cols = np.nonzero(diff)
    assert cols.size > 0
    assert cols.min() >= g.col(0.0) - 2  # starts at the MO centre, points to +x
    assert cols.max() == pytest.approx(g.col(0.0) + render.ARROW_PX_PER_SCALE, abs=2)
    assert np.all(np.abs(rows - g.row(1e-3)) < 8)
    down = frame(force_x=0.0, force_z=-2e-6)
    rows, cols = np.nonzero(np.any(none != down, axis=-1))
    assert rows.max() == pytest.approx(g.row(1e-3) + 2 * render.ARROW_PX_PER_SCALE, abs=2)
    # tiny forces: no arrow
    assert np.array_equal(none, frame(force_x=1e-12, force_z=0.0))


@pytest.mark.parametrize("kw", [
    dict(x=1e308, x_m=-1e308, x_ref=1.7e308),
    dict(x=-1.7e308, x_m=-1.7e308, x_ref=1.7e308),
    dict(x=0.5, x_m=-0.5, x_ref=-3.0),
    dict(force_x=1.7e308, force_z=-1.7e308, normal_force=1.7e308),
    dict(force_x=1e-300, force_z=0.0, force_scale=1e-300),
    dict(theta_m=1e6, regime=7, t=-1e300, t_max=5.0),
    dict(regime=1e300, depth=-1e300, magnet_side=1e300, radius=1e300),
    dict(view_half_width=1e-9),
    dict(view_half_width=1e9),
    dict(width=64, height=48),
])
def test_any_finite_input_renders(kw):
    img = frame(**kw)
    assert img.shape[-1] == 3 and img.dtype == np.uint8


def test_mo_stays_in_view_when_far_from_magnet():
    for x, x_m in ((0.3, -0.2), (-0.3, 0.2), (1e6, 0.0)):
        img = frame(x=x, x_m=x_m, regime=3)
        assert color_mask(img, render.REGIME_COLORS[3]).sum() > 100
        # the off-screen magnet still leaves a red/blue edge marker
        assert color_mask(img, render.NORTH_COLOR).any() and color_mask(img, render.SOUTH_COLOR).any()


def test_fast_enough():
    kw = dict(BASE, force_x=1e-6, force_z=-1e-6, theta_m=0.7, t=1.0, t_max=10.0)
    render.render_frame(**kw)
    n = 50
    t0 = time.perf_counter()
    for i in range(n):
        render.render_frame(**{**kw, "x": 1e-4 * i, "theta_m": 0.02 * i})
    per_frame = (time.perf_counter() - t0) / n
    assert per_frame < 0.02  # ~1-2 ms typical; loose bound against noisy CI machines


def test_large_upward_force_is_capped_below_hud():
    g = render.view_geometry(x=0.0, x_m=0.0)
    img = frame(force_x=0.0, force_z=1e-3)
    capped = color_mask(img, render._ARROW_CAPPED)
    assert capped.any()
    rows, _ = np.nonzero(capped)
    assert rows.min() >= g.hud_h
    assert not color_mask(frame(force_x=0.5e-6, force_z=0.0), render._ARROW_CAPPED).any()
