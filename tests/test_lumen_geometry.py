"""Lumen geometry of MagNav-Lumen (issue 23 item 4, physics/lumen_geometry.py): the curve, the kernel arrays, the
closest-point query, validation, strict YAML, the procedural families and the reference along the path."""

import math
from pathlib import Path

import numpy as np
import pytest

from magnav_gym.config import ConfigError
from magnav_gym.params import ParameterError, PlantParams, UserInputError, replace
from magnav_gym.physics import lumen_geometry as G
from magnav_gym.physics.reference import reference_values
from magnav_gym.scenarios import build_row

CONFIGS = Path(__file__).resolve().parent.parent / "configs" / "lumens"


def arc_points(R, angle, n, start=(-0.02, -0.02)):
    phi = np.linspace(0.0, angle, n)
    return tuple(zip(start[0] + R * np.sin(phi), start[1] + R * (1 - np.cos(phi))))


def y_lumen(target="right"):
    return G.draw_lumen("y_junction", np.random.default_rng(5), G.LumenFamilies(
        y_junction=G.YJunctionFamily(heading=(0.3, 0.3)))) if target is None else G.Lumen(
        centerline=((-0.03, 0.0), (-0.01, 0.0), (0.0, 0.0), (0.01, 0.002), (0.02, 0.006), (0.03, 0.011)),
        width=4e-3, branches=(G.Branch("right", ((0.0, 0.0), (0.01, -0.002), (0.02, -0.006), (0.03, -0.011))),),
        target=target)


def brute_closest(a, xy):
    """(distance, s, signed d) of each point to the nearest segment of every path, by numpy."""
    segs = [np.arange(a.path_start[k], a.path_start[k + 1] - 1) for k in range(len(a.path_start) - 1)]
    i = np.concatenate(segs)
    A, D = a.points[i], a.points[i + 1] - a.points[i]
    w = xy[:, None, :] - A[None]
    u = np.clip((w * D[None]).sum(-1) / (D * D).sum(-1)[None], 0.0, 1.0)
    q = w - u[..., None] * D[None]
    dist = np.hypot(q[..., 0], q[..., 1])
    j = np.argmin(dist, axis=1)
    rows = np.arange(len(xy))
    s = a.s[i[j]] + u[rows, j] * (a.s[i[j] + 1] - a.s[i[j]])
    sign = np.sign(D[j, 0] * w[rows, j, 1] - D[j, 1] * w[rows, j, 0])
    return dist[rows, j], s, sign * dist[rows, j]


# ------------------------------------------------------------------------------------------- curve
def test_curve_passes_through_points_and_is_c1_at_them():
    rng = np.random.default_rng(0)
    x = np.linspace(-0.04, 0.04, 9)
    pts = np.stack([x, 0.01 * np.sin(60 * x) + 0.002 * rng.normal(size=9)], axis=1)
    c = G.Curve(pts)
    assert np.allclose(c.spline(c.u), pts, atol=1e-15)
    d1 = c.spline.derivative(1)
    eps = 1e-9 * c.u[-1]
    for u in c.u[1:-1]:
        tl, tr = d1(u - eps), d1(u + eps)
        tl, tr = tl / np.linalg.norm(tl), tr / np.linalg.norm(tr)
        assert np.linalg.norm(tl - tr) < 1e-6
        assert abs(c.curvature_u(u - eps) - c.curvature_u(u + eps)) < 1e-3 * (1 + abs(c.curvature_u(u)))
    # the kernel's tangents turn smoothly too: no jump between neighbouring samples beyond kappa ds
    a = G.Lumen(centerline=G._tuple(pts), width=3e-3).arrays()
    turn = np.arccos(np.clip((a.tangents[1:] * a.tangents[:-1]).sum(1), -1, 1))
    assert np.all(turn <= np.abs(a.curvature).max() * a.ds[0] * 1.01 + 1e-12)


def test_arc_length_sampling_is_uniform():
    c = G.Curve(arc_points(0.02, 2.0, 6) + ((0.03, 0.04),))
    s, p, t, _ = c.uniform(2.5e-4)
    assert np.allclose(np.diff(s), s[1] - s[0], rtol=0, atol=1e-15) and s[1] - s[0] <= 2.5e-4
    # the arc length between successive samples, measured on a 200-times finer polyline of the spline
    u = c.u_of_s(s)
    fine = np.concatenate([np.linspace(a, b, 200, endpoint=False) for a, b in zip(u[:-1], u[1:])] + [u[-1:]])
    q = c.spline(fine)
    seg = np.hypot(*np.diff(q, axis=0).T).reshape(-1, 200).sum(axis=1)
    assert np.allclose(seg, s[1] - s[0], rtol=1e-7)
    assert np.allclose(np.hypot(t[:, 0], t[:, 1]), 1.0, atol=1e-14)


def test_arc_curvature_is_one_over_R_and_length_R_theta():
    R, ang = 0.025, 2.0
    c = G.Curve(arc_points(R, ang, 25))  # points every 4.8 deg, as the arc family places them
    s, _, _, k = c.uniform(2.5e-4)
    assert abs(c.length - R * ang) < 1e-7 * R
    inner = (s > 0.1 * c.length) & (s < 0.9 * c.length)
    assert np.allclose(k[inner] * R, 1.0, atol=1e-3)  # measured 5.8e-4
    assert np.allclose(k * R, 1.0, atol=6e-3)  # the not-a-knot ends: measured 4.9e-3
    fine = G.Curve(arc_points(R, ang, 49))  # the interpolation error falls as the spacing squared
    s2, _, _, k2 = fine.uniform(2.5e-4)
    assert np.allclose(k2[(s2 > 0.1 * fine.length) & (s2 < 0.9 * fine.length)] * R, 1.0, atol=2e-4)
    flipped = G.Curve(np.asarray(arc_points(R, ang, 25)) * [1, -1])  # turning right: negative curvature
    assert np.allclose(flipped.uniform(2.5e-4)[3][inner] * R, -1.0, atol=1e-3)


# ----------------------------------------------------------------------------------- kernel arrays
def test_kernel_arrays_format():
    lu = y_lumen()
    a = lu.arrays(3e-4)
    for name in ("points", "tangents", "curvature", "s", "ds", "s0", "junction_center", "junction_radius",
                 "target_points", "target_tangents", "target_curvature"):
        arr = getattr(a, name)
        assert arr.dtype == np.float64 and arr.flags.c_contiguous, name
    m = a.points.shape[0]
    assert a.points.shape == (m, 2) and a.tangents.shape == (m, 2) and a.curvature.shape == (m,)
    assert a.path_start.dtype == np.int64 and a.path_start[0] == 0 and a.path_start[-1] == m
    assert a.names == ("main", "right") and a.target_path == 1
    assert a.half_width == 2e-3 and np.all(a.ds <= 3e-4)
    for k in range(2):
        rows = slice(a.path_start[k], a.path_start[k + 1])
        assert np.allclose(np.diff(a.s[rows]), a.ds[k], atol=1e-15)
        assert np.allclose(np.hypot(*np.diff(a.points[rows], axis=0).T), a.ds[k], rtol=1e-4)
        assert a.s[rows][0] == a.s0[k]
    # the branch starts at its junction, whose arc length is the main's there
    assert np.allclose(a.points[a.path_start[1]], (0.0, 0.0)) and a.s0[1] == pytest.approx(lu.junctions[0])
    j = a.junction_row[1]
    assert a.s[j] <= a.s0[1] <= a.s[j + 1]
    assert a.target_length == pytest.approx(lu.junctions[0] + lu.curves[1].length)
    with pytest.raises(ParameterError, match="ds_max"):
        lu.arrays(0.0)
    pts, tan, ds, hw = a.path(1)
    assert np.array_equal(pts, a.points[a.path_start[1]:]) and ds == a.ds[1] and hw == a.half_width
    assert a.target()[0] is a.target_points and a.target()[2] == a.target_ds


def test_arrays_feed_the_plant_lumen():
    plant = pytest.importorskip("magnav_gym.physics.lumen_plant")
    a = y_lumen().arrays()
    for arrays in (a.path(0), a.path(1), a.target()):
        lu = plant.Lumen(*arrays)  # its own checks: shapes, unit tangents, chords <= ds
        assert lu.n_points == len(arrays[0])


# ----------------------------------------------------------------------------------- closest point
@pytest.mark.parametrize("family", ["arc", "sbend", "smooth", "y_junction"])
def test_closest_point_matches_brute_force(family):
    rng = np.random.default_rng(11)
    lu = G.draw_lumen(family, np.random.default_rng(2))
    a = lu.arrays()
    rows = rng.integers(0, len(a.points), 400)
    xy = a.points[rows] + rng.normal(size=(400, 2)) * lu.width * 0.5  # inside, at and beyond the walls
    m = len(a.points)
    for prev in (np.clip(rows + rng.integers(-30, 30, 400), 0, m - 2),  # tracking
                 rng.integers(0, m - 1, 400),  # a stale index anywhere
                 np.full(400, -1)):  # none: global
        r = G.closest_points(a, xy, prev)
        dist, s, d = brute_closest(a, xy)
        assert np.allclose(np.abs(r["d"]), dist, rtol=0, atol=1e-15)
        assert np.allclose(r["d"], d, atol=1e-15)
        assert np.allclose(r["s"], s, atol=1e-12)
        assert np.allclose(r["d_left"], a.half_width - r["d"]) and np.allclose(r["d_right"], a.half_width + r["d"])
        seg = r["index"]
        assert np.all((seg >= 0) & (seg < m - 1))


def test_closest_point_near_the_junction():
    lu = y_lumen()
    a = lu.arrays()
    rng = np.random.default_rng(4)
    xy = rng.uniform((-0.004, -0.004), (0.015, 0.004), size=(600, 2))  # the stem's end, the carina, both daughters
    for prev in (np.full(600, a.path_start[1]), np.full(600, a.junction_row[1]), np.full(600, -1)):
        r = G.closest_points(a, xy, prev)
        dist, s, d = brute_closest(a, xy)
        assert np.allclose(r["d"], d, atol=1e-15) and np.allclose(r["s"], s, atol=1e-12)
    on_branch = np.searchsorted(a.path_start, r["index"], side="right") - 1 == 1
    assert 50 < on_branch.sum() < 550  # both paths are nearest somewhere in the box


def test_closest_point_tracks_a_walk_through_the_junction():
    lu = y_lumen()
    a = lu.arrays()
    rng = np.random.default_rng(8)
    p, _, _ = lu.target_point(np.linspace(0, lu.target_length, 400))
    xy = p + rng.normal(size=p.shape) * 3e-4
    prev, got = -1, []
    for q in xy:
        r = G.closest_points(a, q[None], prev)
        prev = int(r["index"][0])
        got.append((r["s"][0], r["d"][0]))
    dist, s, d = brute_closest(a, xy)
    assert np.allclose(np.array(got), np.stack([s, d], axis=1), atol=1e-12)


# -------------------------------------------------------------------------------------- validation
@pytest.mark.parametrize("kwargs, match", [
    (dict(centerline=((0.0, 0.0),)), "at least 2"),
    (dict(centerline=()), "at least 2"),
    (dict(centerline=((0.0, 0.0), (float("nan"), 0.01))), "not finite"),
    (dict(centerline=((0.0, 0.0), (0.01, float("inf")))), "not finite"),
    (dict(centerline=((0.0, 0.0), (0.01, 0.0), (0.01, 0.0), (0.02, 0.0))), "coincide"),
    (dict(centerline=((0.0, 0.0), (0.02, 0.0)), width=float("nan")), "width"),
    (dict(centerline=((0.0, 0.0), (0.02, 0.0)), width=4.0), "millimetres"),
    (dict(centerline=arc_points(0.0015, 1.5, 10)), "curvature radius 1.47 mm .* below w/2 = 2 mm"),
    (dict(centerline=((-0.02, -0.02), (0.02, 0.02), (0.02, -0.02), (-0.02, 0.02)), width=3e-3), "crosses itself"),
    (dict(centerline=arc_points(0.01, 2 * math.pi - 0.3, 60)), "walls overlap"),
    (dict(centerline=((0.0, 0.0), (0.02, 0.0)), target="left"), "names no branch"),
    (dict(centerline=((0.0, 0.0), (0.02, 0.0)), branches=(G.Branch("main", ((0.01, 0.0), (0.02, 0.01))),)),
     "reserved"),
    (dict(centerline=((0.0, 0.0), (0.03, 0.0)), branches=(G.Branch("b", ((0.01, 0.0), (0.02, 0.01))),
                                                          G.Branch("b", ((0.02, 0.0), (0.03, 0.01))))), "twice"),
    (dict(centerline=((0.0, 0.0), (0.03, 0.0)), branches=(G.Branch("b", ((0.01, 0.0005), (0.02, 0.01))),)),
     "off the main centreline"),
    (dict(centerline=((0.0, 0.0), (0.04, 0.0)), branches=(G.Branch("b", ((0.01, 0.0), (0.03, 0.001))),)),
     "never leaves"),
    (dict(centerline=((0.0, 0.0), (0.05, 0.0)), branches=(G.Branch("b", (
        (0.0, 0.0), (0.01, 0.008), (0.02, 0.012), (0.03, 0.008), (0.04, 0.001))),)), "comes back"),
])
def test_bad_geometry_is_refused_with_the_fix(kwargs, match):
    kw = {"width": 4e-3, **kwargs}
    with pytest.raises(ParameterError, match=match) as info:
        G.Lumen(**kw)
    assert "\n" not in str(info.value) and isinstance(info.value, UserInputError)


def test_lumen_stores_tuples_and_pickles():
    import pickle

    lu = G.Lumen(centerline=np.array([[0.0, 0.0], [0.01, 0.001], [0.03, 0.0]]), width=3e-3,
                 branches=[G.Branch("b", [[0.01, 0.001], [0.02, 0.015]])], target="b")
    assert lu.centerline == ((0.0, 0.0), (0.01, 0.001), (0.03, 0.0)) and isinstance(lu.branches, tuple)
    assert lu.branches[0].centerline == ((0.01, 0.001), (0.02, 0.015)) and hash(lu) == hash(lu)
    again = pickle.loads(pickle.dumps(lu))
    assert again == lu and np.array_equal(again.arrays().points, lu.arrays().points)


def test_default_lumen_is_a_straight_lumen_along_x():
    lu = G.Lumen()
    assert lu.check() is lu and lu.length == pytest.approx(0.1) and lu.width == 4e-3
    assert np.allclose(lu.arrays().curvature, 0.0) and G.load_lumen({"width": 3e-3}).centerline == lu.centerline


def test_plant_rules_width_and_travel():
    ok = G.Lumen(centerline=((-0.05, 0.0), (0.05, 0.0)), width=3e-3)
    assert ok.check() is ok
    with pytest.raises(ParameterError, match=r"below the MO's diameter 2 mm .*at least 0.002 m"):
        G.Lumen(centerline=((-0.05, 0.0), (0.05, 0.0)), width=1.9e-3).check()
    big = replace(PlantParams(), **{"mo.radius": 1.6e-3})
    with pytest.raises(ParameterError, match="diameter 3.2 mm"):
        ok.check(big)
    with pytest.raises(ParameterError, match="outside the magnet's travel"):
        G.Lumen(centerline=((-0.05, 0.0), (0.07, 0.0)), width=3e-3).check()
    with pytest.raises(ParameterError, match="outside the magnet's travel"):  # y too, and the spline's bulge
        G.Lumen(centerline=((-0.05, 0.0), (-0.02, 0.059), (0.02, 0.059), (0.05, 0.0)), width=3e-3).check()


# -------------------------------------------------------------------------------------------- YAML
def test_shipped_example_lumens_load():
    files = sorted(CONFIGS.glob("*.yaml"))
    assert len(files) >= 3
    kinds = set()
    for f in files:
        lu = G.load_lumen(f)
        kinds.add(len(lu.branches))
        lu.arrays()
    assert {0, 1} <= kinds
    arc = G.load_lumen(CONFIGS / "arc.yaml").curves[0]  # a quarter circle of R = 30 mm
    s, _, _, k = arc.uniform(2.5e-4)
    assert abs(arc.length - 0.015 * math.pi) < 1e-6
    assert np.allclose(k[(s > 0.1 * arc.length) & (s < 0.9 * arc.length)] * 0.03, 1.0, atol=2.5e-3)
    assert G.load_lumen("configs/lumens/y_junction.yaml").target != "main"


def test_yaml_strict_loading(tmp_path):
    good = {"centerline": [[-0.03, 0.0], [0.0, 0.0], [0.03, 0.0]], "width": "4e-3"}
    lu = G.load_lumen({"lumen": good})
    assert lu == G.load_lumen(good) and lu.width == 4e-3 and lu.centerline[1] == (0.0, 0.0)
    with pytest.raises(ConfigError, match=r"unknown config key 'lumen.widht'. Did you mean 'width'"):
        G.load_lumen({"centerline": good["centerline"], "widht": 4e-3})
    branch = {"name": "up", "centreline": [[0.0, 0.0], [0.02, 0.02]]}
    with pytest.raises(ConfigError, match=r"lumen.branches\[0\].centreline'. Did you mean 'centerline'"):
        G.load_lumen({**good, "branches": [branch]})
    with pytest.raises(ConfigError, match=r"lumen.centerline\[1\]: expected 2 values"):
        G.load_lumen({**good, "centerline": [[0.0, 0.0], [0.01, 0.0, 0.0]]})
    with pytest.raises(ConfigError, match="names no branch"):
        G.load_lumen({**good, "target": "up"})
    with pytest.raises(ConfigError, match="below the MO's diameter"):
        G.load_lumen({**good, "width": 1e-3})
    f = tmp_path / "l.yaml"
    f.write_text("lumen:\n  centerline: [[0, 0], [0.02, 0]]\n  width: 3.0e-3\nwidth: 1\n")
    with pytest.raises(ConfigError, match="single top-level key 'lumen'"):
        G.load_lumen(f)
    with pytest.raises(ConfigError, match="not found"):
        G.load_lumen(tmp_path / "missing.yaml")


# ---------------------------------------------------------------------------------------- families
@pytest.mark.parametrize("family", G.LUMEN_FAMILIES)
def test_families_are_valid_inside_the_travel_and_deterministic(family):
    plant = PlantParams()
    fam = getattr(G.LumenFamilies(), family)
    seen = set()
    for seed in range(25):
        lu = G.draw_lumen(family, np.random.default_rng(seed), plant=plant)  # validated on construction + check
        for c in lu.curves:
            p = c.uniform(2e-4)[1]
            assert np.all(np.abs(p) + 0.5 * lu.width <= fam.extent + 1e-9)  # walls inside
            assert c.max_curvature()[0] * 0.5 * lu.width <= 1.0
        seen.add(lu.centerline)
    assert len(seen) == 25
    assert G.draw_lumen(family, np.random.default_rng(7)) == G.draw_lumen(family, np.random.default_rng(7))


def test_family_shapes():
    st = G.draw_lumen("straight", np.random.default_rng(0))
    assert np.allclose(np.asarray(st.centerline)[:, 1], 0.0) and st.centerline[0][0] < st.centerline[-1][0]
    fam = G.ArcFamily(radius=(0.02, 0.02), width=(4e-3, 4e-3))
    a = fam.draw(np.random.default_rng(1))
    k = a.arrays().curvature
    assert np.allclose(np.abs(k) * 0.02, 1.0, atol=5e-3)
    y = G.draw_lumen("y_junction", np.random.default_rng(3))
    targets = {G.draw_lumen("y_junction", np.random.default_rng(s)).target for s in range(12)}
    assert len(y.branches) == 1 and targets >= {"main"} and len(targets) >= 2
    # the branch angle: the daughters' far ends head main_angle + branch_angle apart
    ym = G.YJunctionFamily(main_angle=(0.4, 0.4), branch_angle=(0.6, 0.6), heading=(0.0, 0.0))
    lu = ym.draw(np.random.default_rng(0))
    tm = lu.curves[0].at(lu.length)[1][0]
    tb = lu.curves[1].at(lu.curves[1].length)[1][0]
    assert math.acos(float(np.dot(tm, tb))) == pytest.approx(1.0, abs=0.01)


@pytest.mark.parametrize("cls, kwargs, match", [
    (G.ArcFamily, dict(radius=(0.001, 0.02)), "inner wall would fold"),
    (G.SBendFamily, dict(spacing=(0.005, 0.01)), "tightest bend"),
    (G.SmoothFamily, dict(min_radius=(0.001, 0.01)), "min_radius"),
    (G.YJunctionFamily, dict(daughter=(0.005, 0.01)), "daughter"),
    (G.StraightFamily, dict(length=(0.1, 0.05)), "low <= high"),
    (G.ArcFamily, dict(extent=0.1), "extent"),
])
def test_bad_family_ranges_are_refused(cls, kwargs, match):
    with pytest.raises(ParameterError, match=match):
        G.LumenFamilies(**{next(n for n in G.LUMEN_FAMILIES if isinstance(getattr(G.LumenFamilies(), n), cls)):
                           cls(**kwargs)})


def test_families_load_strictly_as_config_sections():
    from magnav_gym.config import from_dict

    fam = from_dict(G.LumenFamilies, {"arc": {"radius": [0.01, 0.015]}, "y_junction": {"branch_angle": [0.8, 1.0]}})
    assert fam.arc.radius == (0.01, 0.015) and fam.y_junction.branch_angle == (0.8, 1.0)
    with pytest.raises(ConfigError, match="Did you mean 'radius'"):
        from_dict(G.LumenFamilies, {"arc": {"radious": [0.01, 0.015]}})
    with pytest.raises(ParameterError, match="unknown lumen family"):
        G.draw_lumen("spiral", np.random.default_rng(0))


def test_a_family_that_cannot_fit_the_travel_says_so():
    fam = G.StraightFamily(length=(0.2, 0.2))
    with pytest.raises(ParameterError, match="did not fit"):
        fam.draw(np.random.default_rng(0))


# ---------------------------------------------------------------------------- reference along path
def test_target_point_follows_main_then_branch():
    lu = y_lumen()
    sj = lu.junctions[0]
    s = np.array([0.0, 0.5 * sj, sj, sj + 0.01, lu.target_length, lu.target_length + 1.0])
    p, t, _ = lu.target_point(s)
    main_p, main_t, _ = lu.curves[0].at(s[:3])
    br_p, br_t, _ = lu.curves[1].at(s[3:] - sj)
    assert np.allclose(p[:3], main_p, atol=1e-15) and np.allclose(p[3:], br_p, atol=1e-15)
    assert np.allclose(p[2], (0.0, 0.0), atol=1e-12)
    # the tangent is continuous through the junction when the branch leaves tangent to the main
    lu2 = G.YJunctionFamily(heading=(0.0, 0.0)).draw(np.random.default_rng(0))
    sj2 = lu2.junctions[0]
    lu2b = G.Lumen(lu2.centerline, lu2.width, lu2.branches, target=lu2.branches[0].name)
    _, tt, _ = lu2b.target_point([sj2 - 1e-6, sj2 + 1e-6])
    assert np.linalg.norm(tt[0] - tt[1]) < 0.02


def test_path_point_and_reference_point_kernels():
    fam = G.YJunctionFamily(heading=(0.0, 0.0))
    smooth = next(lu for lu in (fam.draw(np.random.default_rng(s)) for s in range(20)) if lu.target != "main")
    for lu, tol in ((smooth, 2e-6), (y_lumen(), 2e-5)):  # the latter's target path has a corner at the junction
        a = lu.arrays()
        s = np.linspace(-0.001, a.target_length + 0.001, 777)
        exact_p, exact_t, _ = lu.target_point(s)
        got = np.array([G.path_point(a.target_points, a.target_tangents, a.target_ds, v) for v in s])
        assert np.abs(got[:, :2] - exact_p).max() < tol  # the chords at ds = 0.25 mm, the junction
        if tol < 1e-5:  # the two splines' tangents at the junction differ by 9e-3 rad here
            away = np.abs(s - lu.junctions[0]) > 1e-3
            assert np.abs(got[away, 2:] - exact_t[away]).max() < 1e-3
            assert np.abs(got[:, 2:] - exact_t).max() < 0.02
    row = build_row(0.004, [], [("ramp", 0.5, 0.5 + (a.target_length - 0.008) / 0.01 + 0.4, 0.01, 0.4)])
    ts = np.linspace(0.0, 12.0, 241)
    sv, vv = reference_values(row, ts)
    assert sv[0] == pytest.approx(0.004) and sv[-1] == pytest.approx(a.target_length - 0.004, abs=1e-12)
    for t, s_ref, v_ref in zip(ts, sv, vv):
        x, y, vx, vy, s_out = G.reference_point(row, t, a.target_points, a.target_tangents, a.target_ds)
        assert s_out == s_ref
        px, py, tx, ty = G.path_point(a.target_points, a.target_tangents, a.target_ds, s_ref)
        assert (x, y) == (px, py) and np.allclose((vx, vy), (v_ref * tx, v_ref * ty), atol=1e-15)


@pytest.mark.parametrize("kind", ["constant_speed", "sine", "point_to_point", "multisine"])
def test_path_references_stay_on_the_path(kind):
    ref = G.PathReference(kind=kind)
    L = 0.09
    ts = np.linspace(0.0, 12.0, 1201)
    for seed in range(6):
        row = ref.draw(np.random.default_rng(seed), L, 12.0)
        s, _ = reference_values(row, ts)
        assert np.all(s >= ref.margin - 1e-6) and np.all(s <= L - ref.margin + 1e-6)
        assert np.ptp(s) > 0.005
    if kind == "constant_speed":
        assert s[0] == pytest.approx(ref.margin) and np.all(np.diff(s) >= -1e-15)
    with pytest.raises(ParameterError, match="shorter than twice"):
        ref.draw(np.random.default_rng(0), 0.005, 12.0)
    with pytest.raises(ParameterError, match="kind"):
        G.PathReference(kind="spiral").draw(np.random.default_rng(0), L, 12.0)


@pytest.mark.slow
@pytest.mark.parametrize("family", G.LUMEN_FAMILIES)
def test_families_valid_on_many_seeds(family):
    """500 seeds per family: every draw passes validation and the plant check (raises otherwise)."""
    plant = PlantParams()
    for seed in range(500):
        G.draw_lumen(family, np.random.default_rng(seed), plant=plant)
