"""Path-frame observation features of MagNav-Lumen (envs/lumen_observation.py, issue 23 item 6): hand computations
on a straight lumen and an arc (exact geometry), forks of a Y-junction, rotation invariance, the tracker, the
batch and the layout."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from magnav_gym.config import ConfigError, from_dict
from magnav_gym.envs import lumen_observation as O
from magnav_gym.params import ParameterError, UserInputError
from magnav_gym.physics import lumen_geometry as G

CONFIGS = Path(__file__).resolve().parent.parent / "configs" / "lumens"
LAYOUT = O.PathLayout()


def feat(row, name, layout=LAYOUT):
    return row[..., layout.index[name]]


def rot(a):
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def test_straight_lumen_by_hand():
    h = math.radians(30.0)
    t, n = np.array([math.cos(h), math.sin(h)]), np.array([-math.sin(h), math.cos(h)])
    start = np.array([-0.03, -0.01])
    lumen = G.Lumen(centerline=(tuple(start), tuple(start + 0.08 * t)), width=4e-3)
    a = lumen.arrays()
    # MO 30 mm along, 0.6 mm right of the centreline; references ahead, behind and beyond the end
    cases = [(0.03, -6e-4, 0.045), (0.01, 1.5e-3, 0.002), (0.075, 0.0, 0.079)]
    xy = np.array([start + s * t + d * n for s, d, _ in cases])
    f = O.path_features(a, xy, [c[2] for c in cases])
    for row, (s, d, s_ref) in zip(f, cases):
        assert feat(row, "e_along") == pytest.approx(s_ref - s, abs=1e-12)
        assert feat(row, "e_cross") == pytest.approx(d, abs=1e-12)
        assert feat(row, "ref_along") == pytest.approx(s_ref - s, abs=1e-12)
        assert feat(row, "ref_across") == pytest.approx(-d, abs=1e-12)
        assert feat(row, "wall_left") == pytest.approx(2e-3 - d, abs=1e-12)
        assert feat(row, "wall_right") == pytest.approx(2e-3 + d, abs=1e-12)
        assert feat(row, "to_end") == pytest.approx(0.08 - s, abs=1e-12)
        assert feat(row, "on_route") == 1.0
        assert (feat(row, "fork_dist"), feat(row, "fork_side")) == (0.02, 0.0)
        assert feat(row, "heading_cos") == pytest.approx(t[0], abs=1e-12)
        assert feat(row, "heading_sin") == pytest.approx(t[1], abs=1e-12)
        look = row[LAYOUT.slices["lookahead"]]
        names = LAYOUT.names[LAYOUT.slices["lookahead"]]
        want = {"cos": 1.0, "sin": 0.0, "curv": 0.0}
        for name, v in zip(names, look):
            assert v == pytest.approx(want[name.split("_")[-2] if name.startswith("dir") else "curv"], abs=1e-12)


def arc_lumen(R, angle, left=True, width=4e-3, centre=(0.005, 0.01)):
    """Points every 1 degree on a circle, leaving (centre - (0, R)) along +x, turning left (or right)."""
    phi = np.linspace(0.0, angle, int(round(math.degrees(angle))) + 1)
    sg = 1.0 if left else -1.0
    pts = np.stack([centre[0] + R * np.sin(phi), centre[1] - sg * R * np.cos(phi)], axis=1)
    return G.Lumen(centerline=tuple(map(tuple, pts)), width=width)


@pytest.mark.parametrize("left", [True, False])
def test_arc_by_hand(left):
    R, sg, c = 0.02, 1.0 if left else -1.0, np.array([0.005, 0.01])
    # 5e-5 m samples: the chords' sagitta ds^2 / 8R is 1.6e-8 m; the spline through points 1 degree apart
    # keeps kappa R within ~3e-5 of 1 away from its ends
    a = arc_lumen(R, 2 * math.pi / 3, left).arrays(ds_max=5e-5)
    params = O.PathObservationParams(lookahead=(0.0, 0.003, 0.01))
    lay = O.PathLayout(params)

    def point(s, rho=R):  # the circle's point at arc length s, at radius rho from the centre
        p = s / R
        return c + rho * np.array([math.sin(p), -sg * math.cos(p)])

    cases = [(0.012, 6e-4, 0.02), (0.02, -1.2e-3, 0.015), (0.025, 0.0, 0.03)]  # (s, d (+ left), s*)
    # the centre is on the left of a left turn: d > 0 is nearer to it
    xy = np.array([point(s, R - sg * d) for s, d, _ in cases])
    f = O.LumenObserver(a, len(xy), params).compute(xy, np.array([c_[2] for c_ in cases]))
    for row, (s, d, s_ref) in zip(f, cases):
        p = s / R
        t = np.array([math.cos(p), sg * math.sin(p)])
        n = np.array([-t[1], t[0]])
        e = point(s_ref) - point(s, R - sg * d)
        assert feat(row, "e_along", lay) == pytest.approx(s_ref - s, abs=1e-7)
        assert feat(row, "e_cross", lay) == pytest.approx(d, abs=1e-7)
        assert feat(row, "ref_along", lay) == pytest.approx(e @ t, abs=1e-7)
        assert feat(row, "ref_across", lay) == pytest.approx(e @ n, abs=1e-7)
        assert feat(row, "wall_left", lay) == pytest.approx(2e-3 - d, abs=1e-7)
        assert feat(row, "wall_right", lay) == pytest.approx(2e-3 + d, abs=1e-7)
        assert feat(row, "to_end", lay) == pytest.approx(R * 2 * math.pi / 3 - s, abs=1e-7)
        assert feat(row, "heading_cos", lay) == pytest.approx(t[0], abs=1e-6)
        assert feat(row, "heading_sin", lay) == pytest.approx(t[1], abs=1e-6)
        for L in params.lookahead:
            assert feat(row, f"curv_{O._mm(L)}", lay) == pytest.approx(sg / R, rel=1e-4)
            if L > 0:
                assert feat(row, f"dir_cos_{O._mm(L)}", lay) == pytest.approx(math.cos(L / R), abs=1e-6)
                assert feat(row, f"dir_sin_{O._mm(L)}", lay) == pytest.approx(sg * math.sin(L / R), abs=1e-6)


def test_lookahead_beyond_the_end_takes_the_end():
    a = arc_lumen(0.02, math.pi / 2).arrays(ds_max=5e-5)
    L_end = 0.02 * math.pi / 2
    p = O.PathObservationParams(lookahead=(0.0, 0.01))
    xy = np.array([[0.005 + 0.02 * math.sin((L_end - 0.004) / 0.02), 0.01 - 0.02 * math.cos((L_end - 0.004) / 0.02)]])
    row = O.path_features(a, xy, L_end, p)[0]
    lay = O.PathLayout(p)
    # the route turns by 4 mm / R up to its end, and no further
    assert feat(row, "dir_sin_10mm", lay) == pytest.approx(math.sin(0.004 / 0.02), abs=1e-6)
    assert feat(row, "to_end", lay) == pytest.approx(0.004, abs=1e-7)


def y_lumen(target):
    return dataclasses.replace(G.load_lumen(CONFIGS / "y_junction.yaml"), target=target)


@pytest.mark.parametrize("target, side", [("right", -1.0), ("main", 1.0)])
def test_y_junction_fork_and_route(target, side):
    a = y_lumen(target).arrays()
    # junction at the origin, s_J = 30 mm; on the stem 10 mm and 25 mm before it, past it in each daughter,
    # then back on the stem beyond the announcing range
    xy = np.array([[-0.01, 0.0], [-0.025, 0.0], [0.025, 0.0085], [0.02, -0.006], [-0.0005, 0.0]])
    f = O.path_features(a, xy, 0.04)
    assert feat(f[0], "fork_dist") == pytest.approx(0.01, abs=2e-5)
    assert feat(f[0], "fork_side") == side
    assert feat(f[4], "fork_dist") == pytest.approx(5e-4, abs=2e-5)
    assert feat(f[4], "fork_side") == side
    assert (feat(f[1], "fork_dist"), feat(f[1], "fork_side")) == (0.02, 0.0)  # 25 mm > fork_range
    on_main, on_branch = (f[2], f[3])
    assert feat(on_main, "on_route") == (1.0 if target == "main" else 0.0)
    assert feat(on_branch, "on_route") == (1.0 if target == "right" else 0.0)
    wrong = on_main if target == "right" else on_branch
    assert abs(feat(wrong, "e_cross")) > 2e-3  # off the route's channel, though inside the lumen's
    assert feat(wrong, "wall_left") > 0 and feat(wrong, "wall_right") > 0
    right = on_branch if target == "right" else on_main
    assert feat(right, "fork_side") == 0.0 and abs(feat(right, "e_cross")) < 1e-4
    # the look-ahead follows the route: turning right into the branch, left along the main
    assert np.sign(feat(f[4], "dir_sin_10mm")) == side


def test_route_walls_are_the_route_channel():
    a = y_lumen("right").arrays()
    route = O.PathObservationParams(walls="route")
    lay = O.PathLayout(route)
    xy = np.array([[0.025, 0.0085], [-0.01, 3e-4]])  # in the other daughter; on the stem
    f_lumen, f_route = O.path_features(a, xy, 0.04), O.path_features(a, xy, 0.04, route)
    e = feat(f_route, "e_cross", lay)
    assert np.allclose(feat(f_route, "wall_left", lay), 2e-3 - e, atol=1e-15)
    assert np.allclose(feat(f_route, "wall_right", lay), 2e-3 + e, atol=1e-15)
    assert feat(f_route, "wall_left", lay)[0] < 0 < feat(f_lumen, "wall_left")[0]  # walled off in the route's channel
    assert feat(f_route, "wall_left", lay)[1] == pytest.approx(feat(f_lumen, "wall_left")[1], abs=1e-6)
    inv = [i for i, n in enumerate(lay.names) if not n.startswith("wall")]
    assert np.array_equal(f_route[:, inv], f_lumen[:, inv])
    # 5 mm beyond the start of a straight lumen: open-ended along the route, a rounded end for the lumen's
    # closest point (which clamps to the end point)
    straight, beyond = G.Lumen().arrays(), [[-0.055, 1e-3]]
    assert feat(O.path_features(straight, beyond, 0.0, route)[0], "wall_left", lay) == pytest.approx(1e-3, abs=1e-12)
    assert feat(O.path_features(straight, beyond, 0.0)[0], "wall_left") == pytest.approx(
        2e-3 - math.hypot(0.005, 1e-3), abs=1e-12)


def test_forks_of_a_drawn_y_junction_match_its_geometry():
    rng = np.random.default_rng(3)
    for _ in range(6):
        lumen = G.draw_lumen("y_junction", rng)
        a = lumen.arrays()
        (s_j, s_end, side), = O.route_forks(a)
        assert s_j == pytest.approx(a.s0[1])
        assert s_end > s_j
        # the side: where the target's path and the other one are w apart, the target is on that side
        q_t = a.target_points[-1]
        other = a.path(0 if a.target_path == 1 else 1)[0][-1]
        i = int(np.argmin(np.abs(a.s[:a.path_start[1]] - s_j)))
        t = a.tangents[i]
        assert np.sign(t[0] * (q_t - other)[1] - t[1] * (q_t - other)[0]) == side


def scene(alpha, lumen):
    R = rot(alpha)
    move = lambda pts: tuple(map(tuple, np.asarray(pts) @ R.T))  # noqa: E731
    return G.Lumen(centerline=move(lumen.centerline), width=lumen.width, target=lumen.target,
                   branches=tuple(G.Branch(b.name, move(b.centerline)) for b in lumen.branches))


@pytest.mark.parametrize("family, seed", [("y_junction", 1), ("y_junction", 2), ("smooth", 4), ("sbend", 5)])
def test_rotation_about_z_leaves_the_path_frame_features_unchanged(family, seed):
    rng = np.random.default_rng(seed)
    lumen = G.draw_lumen(family, rng)
    a = lumen.arrays()
    # points inside and just outside the walls, spread along every path, with references along the route
    rows = rng.integers(0, len(a.points), 60)
    normal = np.stack([-a.tangents[rows, 1], a.tangents[rows, 0]], axis=1)
    xy = a.points[rows] + normal * rng.uniform(-1.2, 1.2, (60, 1)) * a.half_width
    s_ref = rng.uniform(0.0, a.target_length, 60)
    base = O.path_features(a, xy, s_ref)
    inv = LAYOUT.invariant
    for alpha in (0.7, -2.1, math.pi):
        b = scene(alpha, lumen).arrays()
        f = O.path_features(b, xy @ rot(alpha).T, s_ref)
        assert np.max(np.abs(f[:, inv] - base[:, inv])) <= 1e-9
        h = LAYOUT.slices["heading"]
        assert np.max(np.abs(f[:, h] - base[:, h] @ rot(alpha).T)) <= 1e-12


def test_tracking_equals_a_fresh_search_along_a_walk():
    """The observer's local search from the previous segments gives what a global search gives."""
    lumen = G.draw_lumen("y_junction", np.random.default_rng(2))
    a = lumen.arrays()
    obs = O.LumenObserver(a, 2)
    # env 0 walks along the route, env 1 along the other path, both 0.8 w/2 left of them, in 0.2 mm steps
    other = a.path(0 if a.target_path == 1 else 1)
    walks = []
    for pts, tan in ((a.target_points, a.target_tangents), other[:2]):
        idx = np.linspace(0, len(pts) - 1, 200).astype(int)
        walks.append(pts[idx] + 0.8 * a.half_width * np.stack([-tan[idx, 1], tan[idx, 0]], axis=1))
    out = np.empty((2, len(LAYOUT)))
    for j in range(200):
        xy = np.array([walks[0][j], walks[1][j]])
        obs.compute(xy, np.array([0.03, 0.03]), out)
        assert np.array_equal(out, O.path_features(a, xy, 0.03)), j


def test_batch_slots_scaling_subsets_and_growth():
    lumens = [G.draw_lumen(f, np.random.default_rng(k)).arrays() for k, f in enumerate(("straight", "y_junction",
                                                                                      "arc"))]
    xy = np.array([lu.target_points[len(lu.target_points) // 2] + 1e-4 for lu in lumens])
    s_ref = np.array([0.5 * lu.target_length + 3e-3 for lu in lumens])
    obs = O.LumenObserver(lumens)
    raw = obs.compute(xy, s_ref)
    for i, lu in enumerate(lumens):
        assert np.array_equal(raw[i], O.path_features(lu, xy[i:i + 1], s_ref[i])[0])
    # scaled into a float32 block of a wider buffer, for a subset of envs
    buf = np.full((2, 3 + len(LAYOUT) + 2), 7.0, dtype=np.float32)
    obs.compute(xy, s_ref, buf, envs=np.array([2, 0]), col0=3, scaled=True)
    want = np.clip(raw[[2, 0]] / LAYOUT.scales, -10, 10).astype(np.float32)
    assert np.array_equal(buf[:, 3:3 + len(LAYOUT)], want)
    assert np.all(buf[:, :3] == 7.0) and np.all(buf[:, -2:] == 7.0)
    # a larger lumen into slot 0 grows the storage and leaves the other slots as they were
    big = G.draw_lumen("smooth", np.random.default_rng(9)).arrays(ds_max=1e-4)
    assert len(big.points) > max(len(lu.points) for lu in lumens)
    obs.set_lumen(0, big)
    assert np.all(obs.track[0] == -1)
    xy[0] = big.target_points[100]
    after = obs.compute(xy, s_ref)
    assert np.array_equal(after[1:], raw[1:])
    assert np.array_equal(after[0], O.path_features(big, xy[:1], s_ref[0])[0])
    # one lumen shared by many envs
    shared = O.LumenObserver(lumens[1], 5)
    assert shared.compute(np.tile(xy[1], (5, 1)), np.full(5, s_ref[1])).tolist() == [raw[1].tolist()] * 5


@pytest.mark.parametrize("bad", [math.nan, math.inf])
@pytest.mark.parametrize("where", ["x", "y", "s"])
def test_non_finite_input_is_refused_and_nothing_written(bad, where):
    a = G.Lumen().arrays()
    obs = O.LumenObserver(a, 3)
    xy, s = np.zeros((3, 2)), np.full(3, 0.05)
    if where == "s":
        s[1] = bad
    else:
        xy[1, "xy".index(where)] = bad
    out = np.full((3, len(LAYOUT)), 5.0)
    with pytest.raises(UserInputError, match="env 1 has a non-finite"):
        obs.compute(xy, s, out)
    assert np.all(out == 5.0) and np.all(obs.track == -1)


def test_wrong_shapes_and_inputs_are_refused():
    a = G.Lumen().arrays()
    obs = O.LumenObserver(a, 2)
    with pytest.raises(UserInputError, match="xy must be"):
        obs.compute(np.zeros((3, 2)), np.zeros(3))
    with pytest.raises(UserInputError, match="out must have"):
        obs.compute(np.zeros((2, 2)), np.zeros(2), np.empty((2, 4)))
    with pytest.raises(UserInputError, match="lumens for"):
        O.LumenObserver([a, a], 3)
    with pytest.raises(UserInputError, match="LumenArrays"):
        O.LumenObserver(G.Lumen())


@pytest.mark.parametrize("kw, match", [
    (dict(lookahead=()), "one or more"), (dict(lookahead=(0.0, 5.0)), "millimetres"),
    (dict(lookahead=(0.005, 0.002)), "increasing"), (dict(lookahead=(0.0, 0.0)), "increasing"),
    (dict(lookahead=(math.nan,)), "lookahead"), (dict(fork_range=0.0), "fork_range"),
    (dict(walls="union"), "walls"),
])
def test_params_are_validated(kw, match):
    with pytest.raises(ParameterError, match=match):
        O.PathObservationParams(**kw)


def test_params_load_strictly_and_layout_follows_them():
    p = from_dict(O.PathObservationParams, {"lookahead": [0.0, 0.0025, 0.02], "fork_range": 0.03}, "observation")
    lay = O.PathLayout(p)
    assert lay.names[lay.slices["lookahead"]] == ("curv_0mm", "dir_cos_2.5mm", "dir_sin_2.5mm", "curv_2.5mm",
                                                   "dir_cos_20mm", "dir_sin_20mm", "curv_20mm")
    assert lay.bounds[lay.index["fork_dist"]].tolist() == [-math.inf, 0.03]
    with pytest.raises(ConfigError, match="lookahead"):
        from_dict(O.PathObservationParams, {"look_ahead": [0.0]}, "observation")


def test_layout_is_complete_and_documented():
    lay = LAYOUT
    assert len(set(lay.names)) == len(lay) == len(lay.units) == len(lay.scales) == len(lay.bounds) == len(lay.docs)
    covered = sorted(i for sl in lay.slices.values() for i in range(len(lay))[sl])
    assert covered == list(range(len(lay)))
    assert np.all(lay.scales > 0) and np.all(lay.bounds[:, 0] < lay.bounds[:, 1])
    table = lay.table(first=12).splitlines()
    assert len(table) == 2 + len(lay) and table[2].startswith("| 12 | e_along |")
    # every feature of a real observation lies in its physical bounds
    a = G.draw_lumen("y_junction", np.random.default_rng(0)).arrays()
    xy = a.points[::7] + 1e-4
    f = O.path_features(a, xy, 0.5 * a.target_length)
    assert np.all((f >= lay.bounds[:, 0]) & (f <= lay.bounds[:, 1]))


@pytest.mark.slow
@pytest.mark.stress("lumen_observation")
def test_kernel_stays_in_bounds_under_numba_boundscheck(stress_result):
    res = stress_result
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-4000:]
    assert "in bounds" in res.stdout
