"""Field and force of the four-axis magnet of MagNav-Lumen (docs/model.md §7).

Pose (x_m, y_m, psi, theta), R = R_z(psi) R_y(theta), magnet centre at (x_m, y_m, magnet_z). The oracle is
magpylib's cuboid with scipy's rotation R_z(psi) * R_y(theta) (an independent implementation of both the
closed form and the rotation); every error is relative, so a sign, a swapped axis or a wrong rotation order
fails by O(1).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from magnav_gym.params import MU0, UserInputError, profile, replace
from magnav_gym.physics.forces import magnetic_force
from magnav_gym.physics.lumen_field import lumen_field_H, lumen_force

magpylib = pytest.importorskip("magpylib")
Rotation = pytest.importorskip("scipy.spatial.transform").Rotation

P = profile("P")
ZM = P.magnet_z
Z_MO = P.contact.wall_z + P.mo.radius  # the MO centre on the floor
SIDES = (P.magnet.side_x, P.magnet.side_y, P.magnet.side_z)


def _rotation(psi, theta):
    """Yaw about world z, then tilt about the magnet's own (yawed) y axis: R_z(psi) R_y(theta)."""
    return Rotation.from_rotvec((0.0, 0.0, psi)) * Rotation.from_rotvec((0.0, theta, 0.0))


def _random_poses(rng, n):
    return np.stack([rng.uniform(-0.06, 0.06, n), rng.uniform(-0.06, 0.06, n),
                     rng.uniform(-math.pi, math.pi, n), rng.uniform(-math.pi / 2, math.pi / 2, n)], axis=1)


def _points_around(rng, n, pose, r_min=0.011, r_max=0.04, margin=1e-3):
    """n world points at centre distance [r_min, r_max] from the magnet at `pose`, >= margin outside it."""
    centre = np.array([pose[0], pose[1], ZM])
    rot = _rotation(pose[2], pose[3])
    out = np.empty((0, 3))
    while out.shape[0] < n:
        d = rng.normal(size=(4 * n, 3))
        d *= (rng.uniform(r_min, r_max, 4 * n) / np.linalg.norm(d, axis=1))[:, None]
        keep = np.any(np.abs(rot.inv().apply(d)) > 0.5 * np.asarray(SIDES) + margin, axis=1)
        out = np.vstack([out, d[keep]])
    return out[:n] + centre


def _magpylib_H(points, pose, params=P):
    """magpylib's H (A/m) with our mu0 (docs/model.md §1.3 note ii): magpylib returns J h / mu0_codata."""
    m = params.magnet
    mag = magpylib.magnet.Cuboid(polarization=(0.0, 0.0, MU0 * m.magnetization),
                                 dimension=(m.side_x, m.side_y, m.side_z),
                                 position=(pose[0], pose[1], params.magnet_z),
                                 orientation=_rotation(pose[2], pose[3]))
    return mag.getH(points) * (magpylib.mu_0 / MU0)


def _magpylib_kelvin_force(points, pose, step=1e-6):
    """mu0 chi_e V (H . grad) H with magpylib's H and its Jacobian by second-order central differences.

    Truncation ~ (step / L)^2 ~ 1e-8, round-off ~ eps L / step ~ 1e-12 (L >= 10 mm)."""
    H = _magpylib_H(points, pose)
    jac = np.empty(points.shape + (3,))
    for k in range(3):
        e = np.zeros(3)
        e[k] = step
        jac[:, :, k] = (_magpylib_H(points + e, pose) - _magpylib_H(points - e, pose)) / (2 * step)
    return MU0 * P.mo.chi_effective * P.mo.volume * np.einsum("nij,nj->ni", jac, H)


def test_rotation_is_yaw_then_own_tilt():
    """The test's R_z(psi) * R_y(theta) is scipy's intrinsic 'ZY' Euler sequence (yaw, then tilt about the
    yawed y), and it turns the magnetisation axis to (sin theta cos psi, sin theta sin psi, cos theta)."""
    rng = np.random.default_rng(1)
    for psi, theta in _random_poses(rng, 20)[:, 2:]:
        R = _rotation(psi, theta)
        euler = Rotation.from_euler("ZY", [psi, theta])
        np.testing.assert_allclose(R.as_matrix(), euler.as_matrix(), atol=1e-15)
        axis = [math.sin(theta) * math.cos(psi), math.sin(theta) * math.sin(psi), math.cos(theta)]
        np.testing.assert_allclose(R.apply([0.0, 0.0, 1.0]), axis, atol=1e-15)
        # the tilt axis is the magnet's own horizontal y axis, turned by the yaw
        np.testing.assert_allclose(R.apply([0.0, 1.0, 0.0]), [-math.sin(psi), math.cos(psi), 0.0], atol=1e-15)


def test_field_matches_magpylib_at_random_poses():
    """max relative |H - H_magpylib| <= 1e-9 at 12 random poses x 400 points (11-40 mm from the centre,
    >= 1 mm outside the magnet), one pose per call and one pose per point."""
    rng = np.random.default_rng(2)
    worst = 0.0
    all_pts, all_poses = [], []
    for pose in _random_poses(rng, 12):
        pts = _points_around(rng, 400, pose)
        ref = _magpylib_H(pts, pose)
        got = lumen_field_H(pts, pose, P)
        worst = max(worst, (np.linalg.norm(got - ref, axis=1) / np.linalg.norm(ref, axis=1)).max())
        all_pts.append(pts)
        all_poses.append(np.tile(pose, (len(pts), 1)))
    assert worst <= 1e-9, f"max relative error {worst:.2e}"
    pts, poses = np.vstack(all_pts), np.vstack(all_poses)
    np.testing.assert_array_equal(lumen_field_H(pts, poses, P),
                                  np.vstack([lumen_field_H(p, q[0], P) for p, q in zip(all_pts, all_poses)]))


def test_field_matches_magpylib_for_a_non_cubic_magnet():
    """A 20 x 10 x 5 mm magnet: no symmetry of the cube hides an axis swap in the yaw or the tilt."""
    p = replace(P, **{"magnet.side_y": 0.01, "magnet.side_z": 0.005, "magnet.depth": 0.01})
    rng = np.random.default_rng(3)
    for pose in _random_poses(rng, 6):
        centre = np.array([pose[0], pose[1], p.magnet_z])
        rot = _rotation(pose[2], pose[3])
        d = rng.normal(size=(600, 3))
        d *= (rng.uniform(0.012, 0.04, 600) / np.linalg.norm(d, axis=1))[:, None]
        pts = d[np.any(np.abs(rot.inv().apply(d)) > np.array([0.011, 0.006, 0.0035]), axis=1)] + centre
        ref = _magpylib_H(pts, pose, p)
        err = np.linalg.norm(lumen_field_H(pts, pose, p) - ref, axis=1) / np.linalg.norm(ref, axis=1)
        assert err.max() <= 1e-9, f"pose {pose}: {err.max():.2e}"


def test_force_matches_magpylib_kelvin_form():
    """|F - mu0 chi V (H . grad) H|_magpylib| <= 1e-6 |F| at 8 random poses x 60 points: 40 on the floor
    (the MO's positions) and 20 anywhere 11-40 mm from the magnet. The Kelvin form with magpylib's Jacobian
    is independent of the implemented gradient of |H|^2 (they agree only because curl H = 0)."""
    rng = np.random.default_rng(4)
    worst = 0.0
    for pose in _random_poses(rng, 8):
        floor = np.stack([pose[0] + rng.uniform(-0.03, 0.03, 40), pose[1] + rng.uniform(-0.03, 0.03, 40),
                          np.full(40, Z_MO)], axis=1)
        pts = np.vstack([floor, _points_around(rng, 20, pose)])
        ref = _magpylib_kelvin_force(pts, pose)
        got = lumen_force(pts, pose, P)
        worst = max(worst, (np.linalg.norm(got - ref, axis=1) / np.linalg.norm(ref, axis=1)).max())
    assert worst <= 1e-6, f"max relative error {worst:.2e}"


def test_psi_zero_is_magnav_v0():
    """At psi = 0 the force is MagNav-v0's magnetic_force at the same offset and tilt, for the MO on the floor
    at any (x, y) and any tilt, and for points off the floor. The two are independent (analytic Jacobian here,
    fourth-order differences there), so they agree to the differences' round-off: measured 4e-12 of the
    largest force; per point, at horizontal offsets up to 40 mm, 8e-11 relative at worst on 20 000 points
    (where F is small), and 4e-9 out at 100 mm (the differences' round-off grows with the distance)."""
    rng = np.random.default_rng(5)
    n = 500
    poses = _random_poses(rng, n)
    poses[:, 2] = 0.0
    reach = np.where(np.arange(n) < 400, 0.04, 0.1)  # offsets up to 40 mm, and 100 mm for the last 100
    pts = np.stack([poses[:, 0] + reach * rng.uniform(-1, 1, n), poses[:, 1] + reach * rng.uniform(-1, 1, n),
                    np.full(n, Z_MO)], axis=1)
    pts[::5, 2] += rng.uniform(-0.005, 0.02, 100)
    offsets = pts - np.stack([poses[:, 0], poses[:, 1], np.full(n, ZM)], axis=1)
    ref = magnetic_force(offsets, poses[:, 3], P)
    got = lumen_force(pts, poses, P)
    assert np.abs(got - ref).max() <= 2e-11 * np.abs(ref).max()
    rel = np.linalg.norm(got - ref, axis=1) / np.linalg.norm(ref, axis=1)
    near = reach == 0.04
    assert rel[near].max() <= 3e-10, rel[near].max()
    assert rel.max() <= 2e-8


@pytest.mark.parametrize("alpha", [0.7, -2.9, math.pi / 2, 1e-3])
def test_yaw_equivariance(alpha):
    """Turning the points, the magnet's (x_m, y_m) and its yaw together by alpha about the world z axis
    turns the force by alpha: F(Q p, (Q r_m, psi + alpha, theta)) = Q F(p, (r_m, psi, theta)), 1e-12."""
    rng = np.random.default_rng(6)
    n = 400
    poses = _random_poses(rng, n)
    pts = np.stack([poses[:, 0] + rng.uniform(-0.03, 0.03, n), poses[:, 1] + rng.uniform(-0.03, 0.03, n),
                    Z_MO + rng.uniform(-0.001, 0.01, n)], axis=1)
    Q = Rotation.from_rotvec((0.0, 0.0, alpha))
    pts_q = Q.apply(pts)
    poses_q = poses.copy()
    poses_q[:, :2] = Q.apply(np.c_[poses[:, :2], np.zeros(n)])[:, :2]
    poses_q[:, 2] += alpha
    F = lumen_force(pts, poses, P)
    Fq = lumen_force(pts_q, poses_q, P)
    err = np.linalg.norm(Fq - Q.apply(F), axis=1) / np.linalg.norm(F, axis=1)
    assert err.max() <= 1e-12, f"{err.max():.2e}"
    # a yaw of 2 pi, and a half-turn of the tilt (F is quadratic in M), change nothing
    for shift in ((2 * math.pi, 0.0), (0.0, math.pi), (math.pi, 0.0)):
        moved = poses + np.array([0.0, 0.0, *shift])
        if shift[0] == math.pi:  # yaw pi, tilt -theta: the same magnet, R_z(pi) R_y(-t) = R_y(t) R_z(pi)
            moved[:, 3] = -poses[:, 3]
        err = np.linalg.norm(lumen_force(pts, moved, P) - F, axis=1) / np.linalg.norm(F, axis=1)
        assert err.max() <= 1e-9, (shift, err.max())


@pytest.mark.parametrize("dist", [0.15, 0.3])
def test_far_field_is_dipole_force(dist):
    """|p - r_m| >> L: F -> (mu0 chi V / 2) grad |H_dip|^2, H_dip = (3 (m . r^) r^ - m) / (4 pi r^3),
    m = M V_mag (sin t cos p, sin t sin p, cos t). For a cube the error falls as (L / r)^4 (no quadrupole):
    measured max err / (L/r)^4 = 0.706, 0.722, 0.725, 0.728 at 60, 100, 150, 300 mm (2000 random directions
    and poses); bounds 0.5-1.0. grad |H_dip|^2 by central differences (step r 1e-5)."""
    rng = np.random.default_rng(int(dist * 100))
    poses = _random_poses(rng, 200)
    d = rng.normal(size=(200, 3))
    d *= dist / np.linalg.norm(d, axis=1)[:, None]
    pts = d + np.stack([poses[:, 0], poses[:, 1], np.full(200, ZM)], axis=1)
    e = np.stack([np.sin(poses[:, 3]) * np.cos(poses[:, 2]), np.sin(poses[:, 3]) * np.sin(poses[:, 2]),
                  np.cos(poses[:, 3])], axis=1)
    m = P.magnet.magnetization * np.prod(SIDES) * e

    def h2(r):
        rr = np.linalg.norm(r, axis=1)[:, None]
        H = (3.0 * np.sum(m * r, axis=1)[:, None] * r / rr**2 - m) / (4.0 * math.pi * rr**3)
        return np.sum(H * H, axis=1)

    s = dist * 1e-5
    grad = np.stack([(h2(d + s * e) - h2(d - s * e)) / (2 * s) for e in np.eye(3)], axis=1)
    Fd = 0.5 * MU0 * P.mo.chi_effective * P.mo.volume * grad
    err = np.linalg.norm(lumen_force(pts, poses, P) - Fd, axis=1) / np.linalg.norm(Fd, axis=1)
    L = max(SIDES)
    assert 0.5 < err.max() / (L / dist) ** 4 < 1.0, f"{err.max():.2e}"  # the cube's finite size, exactly


def test_field_is_divergence_and_curl_free():
    """Outside the magnet trace(dH/dp) = 0 and dH/dp = (dH/dp)^T (curl H = 0), by central differences
    (step 0.2 um, truncation ~ 2e-7 relative at >= 0.5 mm from the surface), relative to |dH/dp|_F: < 1e-6
    at 6 random poses x 50 points."""
    rng = np.random.default_rng(7)
    s = 2e-7
    for pose in _random_poses(rng, 6):
        pts = _points_around(rng, 50, pose, margin=5e-4)
        jac = np.empty((len(pts), 3, 3))
        for k in range(3):
            e = np.zeros(3)
            e[k] = s
            jac[:, :, k] = (lumen_field_H(pts + e, pose, P) - lumen_field_H(pts - e, pose, P)) / (2 * s)
        norm = np.linalg.norm(jac, axis=(1, 2))
        assert (np.abs(np.trace(jac, axis1=1, axis2=2)) / norm).max() < 1e-6
        assert (np.linalg.norm(jac - np.transpose(jac, (0, 2, 1)), axis=(1, 2)) / norm).max() < 1e-6


def test_mirror_across_the_tilt_plane():
    """The magnet is symmetric under reflection through its tilt plane (the yaw frame's x-z plane): in
    that frame F_along and F_z are even in the across offset and F_across is odd (what a table over
    across >= 0 relies on). psi = 0, so the yaw frame is the world frame."""
    rng = np.random.default_rng(8)
    n = 300
    pts = np.stack([rng.uniform(-0.04, 0.04, n), rng.uniform(-0.04, 0.04, n), np.full(n, Z_MO)], axis=1)
    th = rng.uniform(-math.pi / 2, math.pi / 2, n)
    poses = np.stack([np.zeros(n), np.zeros(n), np.zeros(n), th], axis=1)
    F = lumen_force(pts, poses, P)
    Fm = lumen_force(pts * np.array([1.0, -1.0, 1.0]), poses, P)
    np.testing.assert_allclose(Fm, F * np.array([1.0, -1.0, 1.0]), rtol=0, atol=1e-12 * np.abs(F).max())
    assert np.abs(F[:, 1]).max() > 0.1 * np.abs(F).max()  # across the tilt plane the force is not small


@pytest.mark.parametrize("points, pose, match", [
    (np.zeros((4, 2)), (0, 0, 0, 0), r"points must have shape \(n, 3\)"),
    (np.zeros(3), (0, 0, 0, 0), r"points must have shape \(n, 3\)"),
    ([[0.0, np.nan, Z_MO]], (0, 0, 0, 0), "points must be finite"),
    ([[0.0, 0.0, Z_MO]], (0, 0, 0), r"pose must be \(x_m, y_m, psi, theta\)"),
    ([[0.0, 0.0, Z_MO]] * 3, np.zeros((2, 4)), r"pose must be \(x_m, y_m, psi, theta\)"),
    ([[0.0, 0.0, Z_MO]], (0, 0, np.inf, 0), "pose must be finite"),
    ([[0.0, 0.0, Z_MO], [0.001, 0.002, ZM + 0.005]], (0, 0, 0.3, 0.2), "lies inside the magnet"),
    ([["a", 0.0, 0.0]], (0, 0, 0, 0), "numeric arrays"),
])
def test_bad_input_is_refused(points, pose, match):
    with pytest.raises(UserInputError, match=match):
        lumen_force(points, pose, P)


def test_params_must_be_plant_params():
    with pytest.raises(UserInputError, match="params must be a PlantParams"):
        lumen_force([[0.0, 0.0, Z_MO]], (0, 0, 0, 0), {"magnet": None})


def test_force_scale_on_axis():
    """MO on the floor straight above the magnet, theta = 0, any yaw: F = (0, 0, -2.2009e-6) N
    (docs/model.md §3.2, the cube's axis is yaw-invariant)."""
    F = lumen_force([[0.01, -0.02, Z_MO]] * 3, [[0.01, -0.02, psi, 0.0] for psi in (0.0, 0.9, -2.0)], P)
    np.testing.assert_allclose(F, np.tile([0.0, 0.0, -2.2009e-6], (3, 1)), rtol=0, atol=1e-3 * 2.2009e-6)


def test_force_on_the_extensions_of_the_edges():
    """On the extensions of the magnet's edges (where the closed forms are indeterminate and the face terms
    of the Jacobian cancel, ``lumen_field._edge_term``) the force still matches magpylib's Kelvin form, 1e-6.
    Points in the magnet frame (+-a, y, +-c) with |y| > b, and the same with x and y swapped, then posed."""
    a = 0.5 * SIDES[0]
    rng = np.random.default_rng(9)
    local = []
    for sx in (-1, 1):
        for sz in (-1, 1):
            for t in rng.uniform(a + 1e-3, 0.03, 3) * rng.choice([-1, 1], 3):
                local += [[sx * a, t, sz * a], [t, sx * a, sz * a], [sx * a, sz * a, t]]
    local = np.array(local)
    for pose in _random_poses(rng, 3):
        pts = _rotation(pose[2], pose[3]).apply(local) + np.array([pose[0], pose[1], ZM])
        ref = _magpylib_kelvin_force(pts, pose)
        err = np.linalg.norm(lumen_force(pts, pose, P) - ref, axis=1) / np.linalg.norm(ref, axis=1)
        assert err.max() <= 1e-6, f"{err.max():.2e}"


# ------------------------------------------------------------------------------------------- force table
from magnav_gym.physics import lumen_table  # noqa: E402
from magnav_gym.physics.lumen_table import lumen_force_table  # noqa: E402

FULL_SCALE = 2.5e-6  # N, docs/model.md §1.4


def _floor_points(rng, n, poses, reach):
    """World (x, y) of the MO on the floor at yaw-frame offsets uniform in [-reach, reach]^2."""
    u, v = rng.uniform(-reach, reach, n), rng.uniform(-reach, reach, n)
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    return poses[:, :2] + np.stack([c * u - s * v, s * u + c * v], axis=1)


def _table_error(tab, n, seed):
    """max and mean over n random floor points (in the table's range, random poses) of
    max_i |F_table,i - F_exact,i| / 2.5 uN."""
    rng = np.random.default_rng(seed)
    poses = _random_poses(rng, n)
    xy = _floor_points(rng, n, poses, tab.half_range)
    exact = lumen_force(np.column_stack([xy, np.full(n, Z_MO)]), poses, P)
    err = np.abs(tab.force(xy, poses) - exact).max(axis=1) / FULL_SCALE
    return err.max(), err.mean()


@pytest.fixture(scope="module")
def small_table(tmp_path_factory):
    """A coarse table (R = 15 mm, 1 mm, 3 deg: 0.04 s to build) for the contracts of the table code."""
    return lumen_force_table(P, half_range=0.015, step=1e-3, theta_step=math.radians(3.0))


def test_table_nodes_are_the_exact_force(small_table):
    """On the grid nodes (u_i, v_j, theta_l) the table is the closed form, to float32 rounding (6e-8)."""
    tab = small_table
    rng = np.random.default_rng(10)
    n_u, n_v, n_t = tab.data.shape[2], tab.data.shape[1], tab.data.shape[0]
    i, j, k = rng.integers(0, n_u - 1, 200), rng.integers(0, n_v - 1, 200), rng.integers(0, n_t, 200)
    u, v, t = -tab.half_range + i * tab.step, j * tab.step, k * tab.theta_step
    G = tab.lookup(u, v, t)
    exact = lumen_force(np.stack([u, v, np.full(200, Z_MO)], axis=1), np.stack(
        [np.zeros(200), np.zeros(200), np.zeros(200), t], axis=1), P) / P.force_constant
    np.testing.assert_allclose(G, exact, rtol=0, atol=1e-7 * np.abs(exact).max())


def test_table_symmetries_and_period(small_table):
    """The lookup outside the stored domain (v < 0, theta < 0, any theta) applies the exact symmetries: it
    equals the mapped lookup, and the exact force at the same points to the table's error."""
    tab = small_table
    rng = np.random.default_rng(11)
    n = 500
    u, v = rng.uniform(-0.015, 0.015, n), rng.uniform(0, 0.015, n)
    t = rng.uniform(0, math.pi / 2, n)
    G = tab.lookup(u, v, t)
    np.testing.assert_array_equal(tab.lookup(u, -v, t), G * [1, -1, 1])
    np.testing.assert_array_equal(tab.lookup(-u, v, -t), G * [-1, 1, 1])
    np.testing.assert_array_equal(tab.lookup(-u, -v, -t), G * [-1, -1, 1])
    for shift in (math.pi, -math.pi, 3 * math.pi):
        np.testing.assert_allclose(tab.lookup(u, v, t + shift), G, rtol=0, atol=1e-9 * np.abs(G).max())


def test_table_beyond_its_range_is_exact(small_table):
    """|u| or |v| >= R: the exact closed form, and no jump at the edge beyond the interpolation error."""
    tab = small_table
    R = tab.half_range
    u = np.array([R, -R - 1e-4, 0.003, -0.02, 0.05])
    v = np.array([0.001, -0.004, R, -R, 0.0])
    t = np.array([0.3, -1.2, 0.7, 2.0, 0.1])
    exact = lumen_force(np.stack([u, v, np.full(5, Z_MO)], axis=1),
                        np.stack([np.zeros(5), np.zeros(5), np.zeros(5), t], axis=1), P) / P.force_constant
    np.testing.assert_allclose(tab.lookup(u, v, t), exact, rtol=1e-14, atol=0)
    inside = tab.lookup(R - 1e-9, 0.002, 0.4)
    edge = tab.lookup(R + 1e-9, 0.002, 0.4)
    assert np.abs(inside - edge).max() * P.force_constant < 1e-3 * FULL_SCALE


def test_table_error_falls_as_the_grid_squared():
    """Trilinear interpolation: halving every step divides the error by ~4 (measured: max 4.3, mean 4.05;
    3.7-4.7 over other seeds), so the measured error is the interpolation's and not a bug's (a wrong index
    or weight does not converge)."""
    coarse = lumen_force_table(P, half_range=0.012, step=1e-3, theta_step=math.radians(4.0))
    fine = lumen_force_table(P, half_range=0.012, step=5e-4, theta_step=math.radians(2.0))
    (ec, mc), (ef, mf) = _table_error(coarse, 4000, 12), _table_error(fine, 4000, 12)
    assert 3.0 < ec / ef < 5.0 and 3.0 < mc / mf < 5.0, (ec, ef, mc, mf)


@pytest.mark.slow
def test_default_table_error():
    """The default table (R = 30 mm, 0.25 mm, 1 deg, float32, 32 MB) against the exact force at 20 000
    random floor points and poses: measured max 4.5e-4 (5.0e-4 on 200 000 points) and mean 1.6e-5 of the
    2.5 uN full scale (docs/model.md §7.4; largest within 10 mm of the magnet, where the force is). Bounds
    6e-4 and 3e-5."""
    tab = lumen_force_table(P)
    assert tab.data.shape == (91, 121, 241, 3) and tab.data.dtype == np.float32
    worst, mean = _table_error(tab, 20000, 13)
    assert worst < 6e-4 and mean < 3e-5, (worst, mean)


def test_table_disk_cache_roundtrip_and_corrupt_file(tmp_path, monkeypatch):
    monkeypatch.setenv("MAGNAV_CACHE_DIR", str(tmp_path))
    lumen_table._cached.cache_clear()
    kw = dict(half_range=0.01, step=1e-3, theta_step=math.radians(5.0))
    built = lumen_force_table(P, **kw)
    files = list(tmp_path.glob("lumen_force_table_*.npy"))
    assert len(files) == 1 and not list(tmp_path.glob(".*tmp"))
    lumen_table._cached.cache_clear()
    assert np.array_equal(lumen_force_table(P, **kw).data, built.data)
    files[0].write_bytes(b"not a numpy file")
    lumen_table._cached.cache_clear()
    assert np.array_equal(lumen_force_table(P, **kw).data, built.data)
    lumen_table._cached.cache_clear()


@pytest.mark.parametrize("kwargs, match", [
    (dict(step=0.0), "step = 0.0 must be a finite number > 0"),
    (dict(theta_step=float("nan")), "theta_step = nan"),
    (dict(half_range=0.1, step=1e-5), "MB .* at most 400 MB; use coarser steps"),
])
def test_table_bad_grid_is_refused(kwargs, match):
    with pytest.raises(UserInputError, match=match):
        lumen_force_table(P, **kwargs)


def test_table_force_bad_input(small_table):
    with pytest.raises(UserInputError, match=r"xy must have shape \(n, 2\)"):
        small_table.force(np.zeros((3, 3)), (0, 0, 0, 0))
    with pytest.raises(UserInputError, match="pose must be finite"):
        small_table.force(np.zeros((1, 2)), (0, np.nan, 0, 0))
    with pytest.raises(UserInputError, match="params must be a PlantParams"):
        lumen_force_table(object())


def test_jacobian_and_force_against_quadrature_of_the_face_charges():
    """The analytic Jacobian against an independent route with no differencing: the face charges +-M on
    z' = +-c integrated numerically (scipy dblquad), h = (1/4 pi) sum +-int (r - r') / rho^3 dA' and
    dh_i/dx_j = (1/4 pi) sum +-int (delta_ij - 3 d_i d_j / rho^2) / rho^3 dA'. A 20 x 10 x 5 mm magnet
    (no axis symmetry), 2 points 12-30 mm from its centre: J and J h to 1e-11 (measured 2e-15 and 2e-14)."""
    import warnings

    from scipy.integrate import dblquad

    from magnav_gym.physics.field import cuboid_h_local
    from magnav_gym.physics.lumen_field import cuboid_jacobian_local

    a, b, c = 0.01, 0.005, 0.0025
    rng = np.random.default_rng(14)
    for _ in range(2):
        p = rng.normal(size=3)
        p *= rng.uniform(0.012, 0.03) / np.linalg.norm(p)
        h, J = np.zeros(3), np.zeros((3, 3))
        for zf, sign in ((c, 1.0), (-c, -1.0)):
            def integral(f):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # QUADPACK's round-off note at epsrel 1e-12
                    return sign * dblquad(lambda yq, xq: f(p - np.array([xq, yq, zf])), -a, a, -b, b,
                                          epsabs=0, epsrel=1e-12)[0] / (4 * math.pi)
            for i in range(3):
                h[i] += integral(lambda d, i=i: d[i] / (d @ d) ** 1.5)
                for j in range(i, 3):
                    J[i, j] += integral(lambda d, i=i, j=j: (float(i == j) - 3 * d[i] * d[j] / (d @ d))
                                        / (d @ d) ** 1.5)
        J = np.triu(J) + np.triu(J, 1).T
        ha = np.array(cuboid_h_local(*p, a, b, c))
        jxx, jxy, jxz, jyy, jyz, jzz = cuboid_jacobian_local(*p, a, b, c)
        Ja = np.array([[jxx, jxy, jxz], [jxy, jyy, jyz], [jxz, jyz, jzz]])
        assert np.linalg.norm(h - ha) < 1e-11 * np.linalg.norm(h)
        assert np.linalg.norm(J - Ja) < 1e-11 * np.linalg.norm(J)
        assert np.linalg.norm(J @ h - Ja @ ha) < 1e-11 * np.linalg.norm(J @ h)


def test_table_at_the_edges_of_its_grid(small_table):
    """Lookups exactly on and a rounding error inside the edges of every grid axis (u = -R, v = 0, R - eps,
    theta = 0, +-pi/2, wrapped) equal the exact force to the table's error: a clamp or an index off by
    one would read a neighbouring row (or beyond the array) and miss by O(1)."""
    import stress_lumen_kernels

    tab = small_table
    e = stress_lumen_kernels._edges(tab.half_range)
    G = tab.lookup(e[:, 0], e[:, 1], e[:, 2])
    exact = lumen_force(np.stack([e[:, 0], e[:, 1], np.full(len(e), Z_MO)], axis=1),
                        np.stack([np.zeros(len(e)), np.zeros(len(e)), np.zeros(len(e)), e[:, 2]], axis=1), P)
    # the coarse table (1 mm, 3 deg) interpolates to 6.2e-3 of full scale at random points; here 1.4e-3
    assert np.abs(G * P.force_constant - exact).max() < 1e-2 * FULL_SCALE


@pytest.mark.slow
@pytest.mark.stress("lumen_kernels")
def test_lumen_kernels_stay_in_bounds_under_numba_boundscheck(stress_result):
    res = stress_result
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-4000:]
    assert "total" in res.stdout


def test_kept_cell_equals_a_fresh_lookup(small_table):
    """A kernel that keeps the table's cell across calls (lumen_table_world_cached, as plant substeps will;
    ``LumenForceTable.force`` does so along its points) gets what a fresh lookup gives, along a walk that
    crosses many cells, both mirror planes (v = 0, theta = 0), the tilt's period, and the table's edge into
    the exact force."""
    tab = small_table
    s = np.linspace(0.0, 1.0, 20001)
    poses = np.stack([np.full_like(s, 0.01), np.full_like(s, -0.02), 1.5 * s, -2.0 + 5.0 * s], axis=1)
    xy = poses[:, :2] + np.stack([0.02 * np.sin(2 * math.pi * s), 0.006 * np.sin(6 * math.pi * s)], axis=1)
    kept = np.empty((len(s), 3))  # |dx| reaches 20 mm > R = 15 mm: the exact force there
    pts = np.column_stack([xy, np.full(len(s), Z_MO)])
    loads = lumen_table._world_many(tab.data, tab.meta, pts, poses, kept)
    c, sn = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    d = xy - poses[:, :2]
    G = tab.lookup(c * d[:, 0] + sn * d[:, 1], c * d[:, 1] - sn * d[:, 0], poses[:, 3])  # fresh, yaw frame
    fresh = np.stack([c * G[:, 0] - sn * G[:, 1], sn * G[:, 0] + c * G[:, 1], G[:, 2]], axis=1)
    np.testing.assert_allclose(kept, fresh, rtol=0, atol=1e-12 * np.abs(fresh).max())
    np.testing.assert_allclose(tab.force(xy, poses), kept * P.force_constant, rtol=1e-15, atol=0)
    assert 100 < loads < len(s) / 4  # the cell is kept, and it is reloaded where it must be


def test_lateral_pull_spot_values():
    """docs/model.md §3.2: the MO at y = 0, the magnet centre 10 mm to +y (theta = 0): F_y = +0.59 uN toward
    it and F_z = -1.21 uN; the same with the magnet turned a quarter or a half (the cube's symmetries), and
    mirrored with the magnet 10 mm to -y."""
    F = lumen_force([[0.0, 0.0, Z_MO]] * 4, [[0.0, 0.01, 0.0, 0.0], [0.0, 0.01, math.pi / 2, 0.0],
                                            [0.0, 0.01, -math.pi, 0.0], [0.0, -0.01, 0.0, 0.0]], P)
    np.testing.assert_allclose(F[:3, 1], 0.59e-6, rtol=0, atol=0.006e-6)
    np.testing.assert_allclose(F[:, 2], -1.21e-6, rtol=0, atol=0.006e-6)
    np.testing.assert_allclose(F[3, 1], -0.59e-6, rtol=0, atol=0.006e-6)
    np.testing.assert_allclose(F[:, 0], 0.0, rtol=0, atol=1e-12 * np.abs(F).max())


def test_table_force_is_yaw_equivariant(small_table):
    """The table works in the magnet's yaw frame, so turning the MO, the magnet and its yaw together about z
    turns the table force too (to round-off: the yaw-frame offsets agree to ~1e-17 m), as the 2-D plant's
    rotated-scene test (issue 23 item 9) will need of the table path."""
    tab = small_table
    rng = np.random.default_rng(15)
    n = 2000
    poses = _random_poses(rng, n)
    xy = _floor_points(rng, n, poses, 0.018)  # partly beyond R = 15 mm: the exact force there
    F = tab.force(xy, poses)
    for alpha in (0.4, -2.2, math.pi / 2):
        c, s = math.cos(alpha), math.sin(alpha)
        Q = np.array([[c, -s], [s, c]])
        poses_q = poses.copy()
        poses_q[:, :2] = poses[:, :2] @ Q.T
        poses_q[:, 2] += alpha
        Fq = tab.force(xy @ Q.T, poses_q)
        turned = np.column_stack([F[:, :2] @ Q.T, F[:, 2]])
        assert np.abs(Fq - turned).max() <= 1e-12 * np.abs(F).max()
