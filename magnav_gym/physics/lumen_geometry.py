"""Lumens of MagNav-Lumen: centrelines, their kernel arrays, validation, YAML, procedural families and the
reference along the path (docs/model.md §7.6).

A lumen is a channel of width w around a main centreline, optionally with branches that leave the main one at a
junction, and a target path (the main centreline, or the main up to a branch's junction and then that branch).

Curve
-----
Each centreline is a cubic spline through its points (``scipy.interpolate.CubicSpline``, not-a-knot ends) in
the chord-length parameter u (u_0 = 0, u_{i+1} = u_i + |p_{i+1} - p_i|): C2, so its tangent and curvature are
continuous at the input points (two points give the straight segment, three a parabola). Chord length (rather
than a uniform parameter) keeps |dc/du| near 1 between unevenly spaced points. Arc length s(u) is integrated
per knot interval by 16-point Gauss-Legendre and inverted by Newton; curvature is the spline's analytic
kappa = (x' y'' - y' x'') / |c'|^3 (positive: turning left, counter-clockwise).

Kernel arrays (``Lumen.arrays(ds_max)`` -> ``LumenArrays``; every float array float64 and C-contiguous)
----------------------------------------------------------------------------------------------------------
Paths are numbered 0 (main) and 1.. (the branches in their order). Every path is sampled at uniform arc
length with its own step ds[k] <= ds_max (m_k = ceil(L_k / ds_max) + 1 samples, first and last at its ends)
and the paths are concatenated:

    points     (m, 2)   m     centreline samples; path k occupies rows path_start[k] .. path_start[k+1] - 1
    tangents   (m, 2)   -     unit tangents of the spline at the samples (direction of increasing s)
    curvature  (m,)     1/m   signed curvature at the samples (+ = turning left)
    s          (m,)     m     arc length of each sample along its path measured from the main's start:
                              s0[k] + j ds[k] (a branch's s continues the main's at its junction)
    path_start (P+1,)   int64 row offsets; segment i joins rows i and i+1 and exists for
                              path_start[k] <= i <= path_start[k+1] - 2
    ds         (P,)     m     arc-length step of each path
    s0         (P,)     m     arc length (on the main) where each path starts: 0 for the main, the junction's s
    junction_row (P,)   int64 the main's segment holding the junction (-1 for the main)
    junction_center (J, 2), junction_radius (J,), junction_window (J, P, 2): one disc per branch (J = P - 1)
                              holding every point that lies within w/2 of that branch and of another path;
                              window [lo, hi] = the segments of each path that can be nearest to a point in
                              the disc (lo > hi: none)
    half_width float    m     w / 2
    target_*                  the target path resampled on its own: target_points (mt, 2), target_tangents
                              (mt, 2), target_curvature (mt,), target_ds, target_length (s from 0 at the main's
                              start through the junction into the branch); target_path = its path index
    names      (P,)           the paths' names ('main', then the branches')
``LumenArrays.path(k)`` and ``.target()`` give one centreline alone as (points, tangents, ds, half_width), the
single-channel format of ``lumen_plant.Lumen``.

Closest point (``lumen_closest``, numba): the nearest point of the union of the sampled polylines, found by a
hill climb over the segments of the previous index's path, an exhaustive scan of the junction windows when the
point is inside a junction disc, and a global scan when the result lies outside the channel (|d| > w/2) or the
previous index is invalid (< 0). Returns (s, d, i, d_left, d_right): s the arc length of the nearest point, d
the signed cross-track distance (+ = left of the tangent), i the segment, d_left = w/2 - d and d_right =
w/2 + d the distances to the two walls (negative: outside the channel). The walls of a junction are the union
of the paths' channels: a point is inside the lumen iff it lies within w/2 of its nearest centreline, so the
nearest path's d gives the wall contact there too. Why the local search is exact: validation makes the
channel of every path an embedded tube of radius w/2 (curvature radius >= w/2, walls never overlap away from a
junction), inside which the nearest point is the only local minimum of the distance.

Beyond the ends of a path s clamps to the end and d is the signed distance to the end point.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import NamedTuple

import numba as nb
import numpy as np
from scipy.interpolate import CubicSpline

from ..params import ParameterError, PlantParams
from .reference import reference_at

DEFAULT_DS = 2.5e-4  # m: the kernel arrays' arc-length step (the sagitta error ds^2 / 8R is <= 8 um at R = 1 mm)
TRAVEL = 0.06  # m: the magnet's travel in x and in y (issue 23) when no plant is given
JUNCTION_TOL = 1e-6  # m: a branch's first point must lie this close to the main centreline
MAIN = "main"  # the target name of the main centreline

_GL_X, _GL_W = np.polynomial.legendre.leggauss(16)


def _f(default, unit, doc=""):
    return field(default=default, metadata={"unit": unit, "doc": doc})


# ------------------------------------------------------------------------------------------- one curve
class Curve:
    """One centreline: the chord-length cubic spline through ``points`` (n, 2) and its arc length."""

    def __init__(self, points, label: str = "centerline"):
        p = np.asarray(points, dtype=float)
        if p.size == 0:
            p = p.reshape(0, 2)
        if p.ndim != 2 or p.shape[1] != 2:
            raise ParameterError(f"lumen {label}: expected a list of [x, y] points in metres, got shape {p.shape}")
        if p.shape[0] < 2:
            raise ParameterError(f"lumen {label}: {p.shape[0]} point(s); give at least 2 [x, y] points")
        if not np.all(np.isfinite(p)):
            bad = int(np.argwhere(~np.isfinite(p))[0, 0])
            raise ParameterError(f"lumen {label}: point {bad} = {p[bad].tolist()} is not finite; give finite "
                                 "coordinates in metres")
        chord = np.hypot(*np.diff(p, axis=0).T)
        if np.any(chord <= 1e-9):
            i = int(np.argmax(chord <= 1e-9))
            raise ParameterError(f"lumen {label}: points {i} and {i + 1} coincide at {p[i].tolist()}; remove "
                                 "the duplicate")
        self.label = label
        self.nodes = p
        self.u = np.concatenate([[0.0], np.cumsum(chord)])
        self.spline = CubicSpline(self.u, p, axis=0, bc_type="not-a-knot")
        self._d1 = self.spline.derivative(1)
        self._d2 = self.spline.derivative(2)
        a, b = self.u[:-1], self.u[1:]
        xs = 0.5 * (b - a)[:, None] * _GL_X[None, :] + 0.5 * (a + b)[:, None]
        seg = 0.5 * (b - a) * (self._speed(xs) @ _GL_W)
        self.s_knots = np.concatenate([[0.0], np.cumsum(seg)])

    @property
    def length(self) -> float:
        return float(self.s_knots[-1])

    def _speed(self, u):
        d = self._d1(u)
        return np.hypot(d[..., 0], d[..., 1])

    def u_of_s(self, s) -> np.ndarray:
        """The spline parameter at arc lengths s (clamped to [0, L]); Newton on the Gauss-Legendre integral."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        i = np.clip(np.searchsorted(self.s_knots, s, side="right") - 1, 0, len(self.u) - 2)
        a, b = self.u[i], self.u[i + 1]
        sa, sb = self.s_knots[i], self.s_knots[i + 1]
        u = a + (b - a) * (s - sa) / (sb - sa)
        for _ in range(8):
            half = 0.5 * (u - a)
            nodes = half[..., None] * _GL_X + (0.5 * (u + a))[..., None]
            f = sa + half * (self._speed(nodes) @ _GL_W) - s
            u = np.clip(u - f / self._speed(u), a, b)
        return u

    def curvature_u(self, u) -> np.ndarray:
        d1, d2 = self._d1(u), self._d2(u)
        return (d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]) / np.hypot(d1[..., 0], d1[..., 1]) ** 3

    def at(self, s):
        """(points (n, 2), unit tangents (n, 2), curvature (n,)) at arc lengths s."""
        u = self.u_of_s(np.atleast_1d(s))
        d1 = self._d1(u)
        t = d1 / np.hypot(d1[:, 0], d1[:, 1])[:, None]
        return self.spline(u), t, self.curvature_u(u)

    def uniform(self, ds_max: float):
        """Samples at uniform arc length: (s (m,), points, tangents, curvature), step L / (m - 1) <= ds_max."""
        m = int(math.ceil(self.length / ds_max - 1e-9)) + 1
        s = np.linspace(0.0, self.length, max(m, 2))
        return (s, *self.at(s))

    def max_curvature(self) -> tuple[float, np.ndarray]:
        """max |kappa| on a grid of 64 points per knot interval, and the point where it occurs."""
        fine = np.concatenate([np.linspace(a, b, 64, endpoint=False) for a, b in zip(self.u[:-1], self.u[1:])]
                              + [self.u[-1:]])
        k = np.abs(self.curvature_u(fine))
        j = int(np.argmax(k))
        return float(k[j]), self.spline(fine[j])

    def project(self, p) -> tuple[float, float]:
        """(s, distance) of the point of the curve nearest to p (dense samples, then Newton on the parameter)."""
        s, pts, _, _ = self.uniform(min(self.length / 200, 1e-3))
        j = int(np.argmin(np.hypot(*(pts - p).T)))
        u = float(self.u_of_s(s[j]))
        lo, hi = float(self.u_of_s(s[max(j - 1, 0)])), float(self.u_of_s(s[min(j + 1, len(s) - 1)]))
        for _ in range(30):  # minimise |c(u) - p|^2
            c, d1, d2 = self.spline(u), self._d1(u), self._d2(u)
            g = float(np.dot(c - p, d1))
            h = float(np.dot(d1, d1) + np.dot(c - p, d2))
            nu = float(np.clip(u - g / h if h > 0 else u, lo, hi))
            if abs(nu - u) <= 1e-15 * (1.0 + abs(u)):
                break
            u = nu
        a = int(np.clip(np.searchsorted(self.u, u, side="right") - 1, 0, len(self.u) - 2))
        half = 0.5 * (u - self.u[a])
        sv = float(self.s_knots[a] + half * (self._speed(half * _GL_X + 0.5 * (u + self.u[a])) @ _GL_W))
        return sv, float(np.hypot(*(self.spline(u) - p)))


# ----------------------------------------------------------------------------------------- the lumen
@dataclass(frozen=True)
class Branch:
    """A centreline leaving the main one: its first point lies on the main centreline (the junction)."""

    name: str = _f("branch", "-", "the name a target refers to")
    centerline: tuple[tuple[float, float], ...] = _f((), "m", "[x, y] points, the first on the main centreline")


@dataclass(frozen=True)
class Lumen:
    """A channel of width ``width`` around ``centerline`` with optional ``branches``; ``target`` names the
    path to follow (``'main'`` or a branch). Geometry is validated on construction; ``check(plant)`` adds the
    rules that need the plant (the MO's diameter, the magnet's travel)."""

    centerline: tuple[tuple[float, float], ...] = _f(((-0.05, 0.0), (0.05, 0.0)), "m", "[x, y] points of the "
                                                     "main centreline (>= 2); default a straight lumen along x")
    width: float = _f(4e-3, "m", "channel width w (> the MO's diameter 2 r)")
    branches: tuple[Branch, ...] = _f((), "-", "further centrelines, each starting on the main one")
    target: str = _f(MAIN, "-", "'main' or the name of a branch: the path the task follows")

    def __post_init__(self) -> None:
        if not (isinstance(self.width, (int, float)) and math.isfinite(self.width) and self.width > 0):
            raise ParameterError(f"lumen.width = {self.width!r}: give the channel width in metres (> 0)")
        if self.width > 0.05:
            raise ParameterError(f"lumen.width = {self.width} m is wider than 50 mm: did you pass millimetres?")
        if not all(isinstance(b, Branch) for b in self.branches):
            raise ParameterError("lumen.branches: give a list of Branch(name, centerline) entries")
        names = [b.name for b in self.branches]
        for n in names:
            if n == MAIN or names.count(n) > 1:
                raise ParameterError(f"lumen.branches: the name {n!r} is " + (
                    "reserved for the main centreline" if n == MAIN else "used twice") + "; give every branch "
                    "its own name")
        if self.target != MAIN and self.target not in names:
            raise ParameterError(f"lumen.target = {self.target!r} names no branch; give 'main' or one of "
                                 f"{names}")
        curves = self.curves  # checks points (count, finite, duplicates)
        # stored as tuples of floats whatever sequence was given (equality, hashing, to_dict)
        object.__setattr__(self, "centerline", _tuple(curves[0].nodes))
        object.__setattr__(self, "branches", tuple(Branch(b.name, _tuple(c.nodes))
                                                   for b, c in zip(self.branches, curves[1:])))
        for c in curves:
            self._check_curve(c)
        for k, b in enumerate(self.branches, start=1):
            s_j, dist = self._junction_fits[k - 1]
            if dist > JUNCTION_TOL:
                q = curves[0].at(s_j)[0][0]
                raise ParameterError(
                    f"lumen branch {b.name!r} starts at {curves[k].nodes[0].tolist()}, {dist * 1e3:.4g} mm off "
                    f"the main centreline; start it on the main (e.g. at one of its points, or at its nearest "
                    f"point [{q[0]:.9f}, {q[1]:.9f}])")
        self._check_separation()

    # ---------------------------------------------------------------------------- derived (not stored)
    @cached_property
    def curves(self) -> tuple[Curve, ...]:
        """The main curve then the branches' (paths 0, 1, ...)."""
        return (Curve(self.centerline, "centerline"),) + tuple(
            Curve(b.centerline, f"branch {b.name!r} centerline") for b in self.branches)

    @property
    def names(self) -> tuple[str, ...]:
        return (MAIN,) + tuple(b.name for b in self.branches)

    @property
    def half_width(self) -> float:
        return 0.5 * self.width

    @property
    def length(self) -> float:
        """Arc length of the main centreline."""
        return self.curves[0].length

    @cached_property
    def _junction_fits(self) -> tuple[tuple[float, float], ...]:
        """(s on the main, distance from it) of each branch's first point."""
        return tuple(self.curves[0].project(c.nodes[0]) for c in self.curves[1:])

    @property
    def junctions(self) -> tuple[float, ...]:
        """Arc length on the main centreline of each branch's junction."""
        return tuple(s for s, _ in self._junction_fits)

    @property
    def target_path(self) -> int:
        return self.names.index(self.target)

    @property
    def target_length(self) -> float:
        k = self.target_path
        return self.length if k == 0 else self.junctions[k - 1] + self.curves[k].length

    def target_point(self, s):
        """(points (n, 2), unit tangents (n, 2), curvature (n,)) at arc lengths s along the target path (main up to
        the junction, then the target branch), exact on the splines; s is clamped to [0, target_length]."""
        s = np.clip(np.atleast_1d(np.asarray(s, dtype=float)), 0.0, self.target_length)
        k = self.target_path
        if k == 0:
            return self.curves[0].at(s)
        s_j = self.junctions[k - 1]
        on_main = s <= s_j
        p, t, kap = np.empty((s.size, 2)), np.empty((s.size, 2)), np.empty(s.size)
        for mask, curve, off in ((on_main, self.curves[0], 0.0), (~on_main, self.curves[k], s_j)):
            if mask.any():
                p[mask], t[mask], kap[mask] = curve.at(s[mask] - off)
        return p, t, kap

    # -------------------------------------------------------------------------------------- validation
    def _check_curve(self, c: Curve) -> None:
        w = self.width
        kmax, where = c.max_curvature()
        if kmax * 0.5 * w > 1.0:
            raise ParameterError(
                f"lumen {c.label}: curvature radius {1e3 / kmax:.3g} mm near {np.round(where, 6).tolist()} is "
                f"below w/2 = {0.5e3 * w:.3g} mm (the inner wall would fold); smooth the bend (points farther "
                "apart around it) or narrow the lumen")
        s, p, _, _ = c.uniform(min(w / 8, c.length / 8))
        hit = _self_crossing(p)
        if hit is not None:
            raise ParameterError(f"lumen {c.label} crosses itself near {np.round(hit, 6).tolist()}; give points "
                                 "that do not loop over each other")
        d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
        far = np.abs(s[:, None] - s[None, :]) > 0.5 * math.pi * w  # beyond a half turn at radius w/2
        close = far & (d < w * (1 - 1e-9))
        if close.any():
            i, j = np.argwhere(close)[0]
            raise ParameterError(
                f"lumen {c.label}: its walls overlap: the points at s = {s[i] * 1e3:.4g} mm and {s[j] * 1e3:.4g} "
                f"mm are {d[i, j] * 1e3:.3g} mm apart, less than the width {w * 1e3:.3g} mm; move the loops "
                "apart or narrow the lumen")

    def _check_separation(self) -> None:
        """Every branch leaves the channel of every other path (its centreline gets >= w away from it: the
        carina) and never comes back within w of it after."""
        w = self.width
        samples = [c.uniform(w / 8)[1] for c in self.curves]
        for k in range(1, len(samples)):
            for o in range(len(samples)):
                if o == k:
                    continue
                sep = _min_distances(samples[k], samples[o])
                apart = sep >= w
                if not apart.any():
                    raise ParameterError(
                        f"lumen branch {self.names[k]!r} never leaves the channel of {self.names[o]!r} (its "
                        f"centreline stays within w = {w * 1e3:.3g} mm of it); give the branch a larger angle "
                        "or more length")
                first = int(np.argmax(apart))
                back = ~apart[first:]
                if back.any():
                    q = samples[k][first + int(np.argmax(back))]
                    raise ParameterError(
                        f"lumen branch {self.names[k]!r} comes back within w = {w * 1e3:.3g} mm of "
                        f"{self.names[o]!r} near {np.round(q, 6).tolist()} after leaving it (the walls "
                        "overlap); keep the paths apart or narrow the lumen")

    def check(self, plant: PlantParams | None = None) -> Lumen:
        """The rules that need the plant: w >= 2 r (MO radius) and every centreline inside the magnet's travel
        (``drive.x_min`` .. ``drive.x_max``, the same on y); returns self."""
        plant = plant or PlantParams()
        r = plant.mo.radius
        if self.width < 2 * r:
            raise ParameterError(f"lumen.width = {self.width * 1e3:.4g} mm is below the MO's diameter "
                                 f"{2e3 * r:.4g} mm (2 r); widen the lumen to at least {2 * r} m")
        lo, hi = plant.drive.x_min, plant.drive.x_max
        for c in self.curves:
            p = c.uniform(min(self.width / 4, c.length / 4))[1]
            out = np.any((p < lo) | (p > hi), axis=1)
            if out.any():
                q = p[int(np.argmax(out))]
                raise ParameterError(
                    f"lumen {c.label} reaches {np.round(q, 6).tolist()} m, outside the magnet's travel "
                    f"[{lo}, {hi}] m in x and y; move or shrink the lumen (coordinates in metres)")
        return self

    # ------------------------------------------------------------------------------------ kernel arrays
    def arrays(self, ds_max: float = DEFAULT_DS) -> LumenArrays:
        """The kernel representation (see the module docstring)."""
        if not (math.isfinite(ds_max) and 0 < ds_max <= self.width):
            raise ParameterError(f"ds_max = {ds_max} m: must be in (0, w = {self.width}]")
        pts, tan, kap, ss, starts, dss = [], [], [], [], [0], []
        s0 = (0.0,) + self.junctions
        for c, off in zip(self.curves, s0):
            s, p, t, k = c.uniform(ds_max)
            for out, v in ((pts, p), (tan, t), (kap, k), (ss, s + off), (dss, s[1] - s[0])):
                out.append(v)
            starts.append(starts[-1] + len(s))
        points = np.ascontiguousarray(np.concatenate(pts))
        path_start = np.asarray(starts, dtype=np.int64)
        junction_row = np.full(len(self.curves), -1, dtype=np.int64)
        for k, sj in enumerate(self.junctions, start=1):
            junction_row[k] = min(int(sj / dss[0]), path_start[1] - 2)
        center, radius, window = _junction_discs(points, path_start, self.curves, self.junctions, self.width)
        k = self.target_path
        mt = int(math.ceil(self.target_length / ds_max - 1e-9)) + 1
        st = np.linspace(0.0, self.target_length, max(mt, 2))
        tp, tt, tk = self.target_point(st)
        c = np.ascontiguousarray
        return LumenArrays(points, c(np.concatenate(tan)), c(np.concatenate(kap)), c(np.concatenate(ss)),
                           path_start, np.asarray(dss, dtype=float), np.asarray(s0, dtype=float), junction_row,
                           c(center), c(radius), c(window), float(self.half_width), c(tp), c(tt), c(tk),
                           float(st[1] - st[0]), float(self.target_length), int(k), self.names)


class LumenArrays(NamedTuple):
    """The kernel representation of a lumen (module docstring)."""

    points: np.ndarray
    tangents: np.ndarray
    curvature: np.ndarray
    s: np.ndarray
    path_start: np.ndarray
    ds: np.ndarray
    s0: np.ndarray
    junction_row: np.ndarray
    junction_center: np.ndarray
    junction_radius: np.ndarray
    junction_window: np.ndarray
    half_width: float
    target_points: np.ndarray
    target_tangents: np.ndarray
    target_curvature: np.ndarray
    target_ds: float
    target_length: float
    target_path: int
    names: tuple[str, ...]

    def path(self, k: int) -> tuple[np.ndarray, np.ndarray, float, float]:
        """(points, tangents, ds, half_width) of path k alone (copies): one centreline at uniform arc length,
        the format of ``lumen_plant.Lumen``."""
        rows = slice(int(self.path_start[k]), int(self.path_start[k + 1]))
        return self.points[rows].copy(), self.tangents[rows].copy(), float(self.ds[k]), self.half_width

    def target(self) -> tuple[np.ndarray, np.ndarray, float, float]:
        """(points, tangents, ds, half_width) of the resampled target path, as ``path``."""
        return self.target_points, self.target_tangents, self.target_ds, self.half_width


def _min_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """For each point of a (n, 2), its distance to the nearest point of b (m, 2)."""
    out = np.empty(len(a))
    for i in range(0, len(a), 512):
        d = np.hypot(a[i:i + 512, None, 0] - b[None, :, 0], a[i:i + 512, None, 1] - b[None, :, 1])
        out[i:i + 512] = d.min(axis=1)
    return out


def _self_crossing(p: np.ndarray):
    """A point where two non-adjacent segments of the polyline p cross, or None."""
    a, b = p[:-1], p[1:]
    n = len(a)
    if n < 3:
        return None
    d = b - a

    def cross(u, v):
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    ai, di = a[:, None, :], d[:, None, :]
    aj, dj = a[None, :, :], d[None, :, :]
    den = cross(di, dj)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = cross(aj - ai, dj) / den
        u = cross(aj - ai, di) / den
    idx = np.arange(n)
    pair = idx[None, :] > idx[:, None] + 1
    hit = pair & (np.abs(den) > 0) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    if not hit.any():
        return None
    i, j = np.argwhere(hit)[0]
    return a[i] + t[i, j] * d[i]


def _junction_discs(points, path_start, curves, junctions, w):
    """Per branch k: the disc around its junction holding every point within w/2 of branch k and of another
    path, and for every path the range of segments that can be nearest to a point in that disc."""
    n_paths = len(path_start) - 1
    nj = n_paths - 1
    center = np.zeros((max(nj, 0), 2))
    radius = np.zeros(max(nj, 0))
    window = np.zeros((max(nj, 0), n_paths, 2), dtype=np.int64)
    rows = [points[path_start[k]:path_start[k + 1]] for k in range(n_paths)]
    ds = max(float(np.hypot(*np.diff(r, axis=0).T).max()) for r in rows)  # margin: samples vs segments
    for j in range(nj):
        k = j + 1
        jc = rows[k][0]
        reach = 0.0
        for o in range(n_paths):
            if o == k:
                continue
            near_k = _min_distances(rows[k], rows[o]) < w + ds  # branch samples in o's reach, and o's in k's
            near_o = _min_distances(rows[o], rows[k]) < w + ds
            for sel, r in ((near_k, rows[k]), (near_o, rows[o])):
                if sel.any():
                    reach = max(reach, float(np.max(np.hypot(*(r[sel] - jc).T))))
        rad = reach + 0.5 * w + ds
        center[j], radius[j] = jc, rad
        for o in range(n_paths):
            inside = np.flatnonzero(np.hypot(*(rows[o] - jc).T) <= rad + 0.5 * w)
            if inside.size:
                lo = path_start[o] + max(int(inside[0]) - 1, 0)
                hi = path_start[o] + min(int(inside[-1]), len(rows[o]) - 2)
                window[j, o] = lo, hi
            else:
                window[j, o] = 0, -1
    return center, radius, window


# ------------------------------------------------------------------------------------ closest point
@nb.njit(cache=True, inline="always")
def _segment(points, i, px, py):
    """(squared distance, fraction along, signed cross) of p to segment i."""
    ax, ay = points[i, 0], points[i, 1]
    dx, dy = points[i + 1, 0] - ax, points[i + 1, 1] - ay
    wx, wy = px - ax, py - ay
    L2 = dx * dx + dy * dy
    u = (wx * dx + wy * dy) / L2
    if u < 0.0:
        u = 0.0
    elif u > 1.0:
        u = 1.0
    qx, qy = wx - u * dx, wy - u * dy
    return qx * qx + qy * qy, u, dx * wy - dy * wx


@nb.njit(cache=True)
def _path_of(path_start, i):
    for k in range(path_start.shape[0] - 1):
        if i < path_start[k + 1]:  # a path's last row counts as its last segment
            return k
    return path_start.shape[0] - 2


@nb.njit(cache=True)
def _scan(points, lo, hi, px, py, best, bi, bu, bc):
    for i in range(lo, hi + 1):
        d2, u, c = _segment(points, i, px, py)
        if d2 < best:
            best, bi, bu, bc = d2, i, u, c
    return best, bi, bu, bc


@nb.njit(cache=True)
def lumen_closest(points, s, path_start, junction_center, junction_radius, junction_window, half_width,
                  px, py, prev):
    """Nearest point of the lumen's centrelines to (px, py): (s, d, segment, d_left, d_right); module docstring.
    ``prev`` is the previous call's segment, or any row of the path to start on (-1: none, search everything)."""
    best, bi, bu, bc = np.inf, -1, 0.0, 0.0
    n_seg_end = path_start[path_start.shape[0] - 1] - 2
    if 0 <= prev <= n_seg_end:
        k = _path_of(path_start, prev)
        lo, hi = path_start[k], path_start[k + 1] - 2
        i = min(max(prev, lo), hi)
        best, bu, bc = _segment(points, i, px, py)
        bi = i
        step = 1
        d2, u, c = _segment(points, min(i + 1, hi), px, py)
        if not d2 < best:
            step = -1
        j = i + step
        while lo <= j <= hi:
            d2, u, c = _segment(points, j, px, py)
            if d2 < best:
                best, bi, bu, bc = d2, j, u, c
                j += step
            else:
                break
        for q in range(junction_radius.shape[0]):
            ex, ey = px - junction_center[q, 0], py - junction_center[q, 1]
            if ex * ex + ey * ey <= junction_radius[q] * junction_radius[q]:
                for o in range(junction_window.shape[1]):
                    best, bi, bu, bc = _scan(points, junction_window[q, o, 0], junction_window[q, o, 1],
                                             px, py, best, bi, bu, bc)
    if bi < 0 or best > half_width * half_width:
        best, bi, bu, bc = np.inf, -1, 0.0, 0.0
        for k in range(path_start.shape[0] - 1):
            best, bi, bu, bc = _scan(points, path_start[k], path_start[k + 1] - 2, px, py, best, bi, bu, bc)
    dist = math.sqrt(best)
    d = dist if bc >= 0.0 else -dist
    sv = s[bi] + bu * (s[bi + 1] - s[bi])
    return sv, d, bi, half_width - d, half_width + d


@nb.njit(cache=True)
def lumen_closest_batch(points, s, path_start, junction_center, junction_radius, junction_window, half_width,
                        xy, prev, out_s, out_d, out_i, out_left, out_right):
    """``lumen_closest`` for each row of xy (n, 2) with its own previous segment prev (n,), into the outputs."""
    for n in range(xy.shape[0]):
        out_s[n], out_d[n], out_i[n], out_left[n], out_right[n] = lumen_closest(
            points, s, path_start, junction_center, junction_radius, junction_window, half_width,
            xy[n, 0], xy[n, 1], prev[n])


def closest_points(arrays: LumenArrays, xy, prev=None):
    """Vectorised ``lumen_closest``: dict of s, d, index, d_left, d_right for points xy (n, 2)."""
    xy = np.ascontiguousarray(np.atleast_2d(xy), dtype=float)
    n = xy.shape[0]
    prev = np.full(n, -1, dtype=np.int64) if prev is None else np.ascontiguousarray(
        np.broadcast_to(np.asarray(prev, dtype=np.int64), (n,)))
    out = {k: np.empty(n) for k in ("s", "d", "d_left", "d_right")}
    out["index"] = np.empty(n, dtype=np.int64)
    a = arrays
    lumen_closest_batch(a.points, a.s, a.path_start, a.junction_center, a.junction_radius, a.junction_window,
                        a.half_width, xy, prev, out["s"], out["d"], out["index"], out["d_left"], out["d_right"])
    return out


# --------------------------------------------------------------------------- reference along the path
@nb.njit(cache=True)
def path_point(target_points, target_tangents, target_ds, s):
    """(x, y, tx, ty) at arc length s on the resampled target path (s clamped to its ends): linear between
    samples, the tangent interpolated and renormalised."""
    m = target_points.shape[0]
    f = s / target_ds
    if f <= 0.0:
        return target_points[0, 0], target_points[0, 1], target_tangents[0, 0], target_tangents[0, 1]
    i = int(f)
    if i >= m - 1:
        return (target_points[m - 1, 0], target_points[m - 1, 1], target_tangents[m - 1, 0],
                target_tangents[m - 1, 1])
    a = f - i
    x = target_points[i, 0] + a * (target_points[i + 1, 0] - target_points[i, 0])
    y = target_points[i, 1] + a * (target_points[i + 1, 1] - target_points[i, 1])
    tx = target_tangents[i, 0] + a * (target_tangents[i + 1, 0] - target_tangents[i, 0])
    ty = target_tangents[i, 1] + a * (target_tangents[i + 1, 1] - target_tangents[i, 1])
    n = math.sqrt(tx * tx + ty * ty)
    return x, y, tx / n, ty / n


@nb.njit(cache=True)
def reference_point(row, t, target_points, target_tangents, target_ds):
    """The reference point at time t: s*(t), s*'(t) from the 1-D reference row (physics/reference.py) read as
    arc length along the target path; returns (x, y, vx, vy, s*) with the velocity s*' times the tangent."""
    sv, v = reference_at(row, t)
    x, y, tx, ty = path_point(target_points, target_tangents, target_ds, sv)
    length = target_ds * (target_points.shape[0] - 1)
    if sv <= 0.0 or sv >= length:
        v = 0.0
    return x, y, v * tx, v * ty, sv


# Path references reuse the 1-D families' shapes (``scenarios`` rows): s*(t) = offset + the family's x*(t).
@dataclass(frozen=True)
class PathReference:
    """s*(t) along the target path, drawn per episode.

    ``constant_speed``: from ``margin`` to the path's end minus ``margin`` at a speed drawn from ``speed``
    (a RAMP shape entered and left along ``ramp``-second speed smoothsteps, starting at ``start_delay``);
    any other name is a 1-D family of ``scenarios.FAMILIES`` (``sine``, ``point_to_point``, ...) read along s
    around the path's midpoint and scaled to stay within ``margin`` of its ends (``scenarios`` bounds it)."""

    kind: str = _f("constant_speed", "-", "'constant_speed' or a name of scenarios.FAMILIES")
    speed: tuple[float, float] = _f((0.004, 0.012), "m/s", "constant_speed: cruise speed")
    ramp: tuple[float, float] = _f((0.3, 1.0), "s", "constant_speed: speed-up and slow-down duration")
    start_delay: tuple[float, float] = _f((0.0, 1.0), "s", "constant_speed: rest before the transit")
    margin: float = _f(0.004, "m", "distance kept from the path's ends")

    def validate(self) -> None:
        from ..scenarios import FAMILIES, _range

        if self.kind != "constant_speed" and self.kind not in FAMILIES:
            raise ParameterError(f"PathReference.kind = {self.kind!r}: give 'constant_speed' or one of {FAMILIES}")
        _range(self, "speed", 1e-6)
        _range(self, "ramp", 1e-3)
        _range(self, "start_delay")
        if not (math.isfinite(self.margin) and self.margin >= 0):
            raise ParameterError(f"PathReference.margin = {self.margin} m: must be >= 0")

    def draw(self, rng: np.random.Generator, path_length: float, horizon: float) -> np.ndarray:
        """A reference row (physics/reference.py layout) whose s*(t) stays in [margin, L - margin]."""
        from ..scenarios import ScenarioParams, build_row

        self.validate()
        span = path_length - 2 * self.margin
        if span <= 0:
            raise ParameterError(f"target path of {path_length * 1e3:.3g} mm is shorter than twice the reference "
                                 f"margin {self.margin * 1e3:.3g} mm; lower PathReference.margin")
        if self.kind == "constant_speed":
            v, tau, t0 = rng.uniform(*self.speed), rng.uniform(*self.ramp), rng.uniform(*self.start_delay)
            return build_row(self.margin, [], [("ramp", t0, t0 + span / v + tau, v, tau)])
        row = ScenarioParams(kind="family", families=(self.kind,), bound=min(0.5 * span, 0.06),
                             horizon=horizon).sample(rng)
        row[0] += 0.5 * path_length
        return row


# -------------------------------------------------------------------------------------------- YAML
def load_lumen(source: Mapping | str | os.PathLike, plant: PlantParams | None = None) -> Lumen:
    """A ``Lumen`` from a YAML file (top-level key ``lumen:``) or a mapping (``{"lumen": {...}}`` or the section
    itself), by the project's strict loader (unknown keys are errors), checked against ``plant``."""
    from ..config import ConfigError, from_dict, load_yaml

    data = dict(source) if isinstance(source, Mapping) else load_yaml(source)
    if not isinstance(source, Mapping) or "lumen" in data:
        extra = [k for k in data if k != "lumen"]
        if extra or "lumen" not in data:
            raise ConfigError(f"a lumen file has the single top-level key 'lumen' (got {sorted(map(str, data))}); "
                              "put centerline, width, branches and target under lumen:")
        data = data["lumen"]
    lumen = from_dict(Lumen, data, "lumen")
    try:
        return lumen.check(plant)
    except ParameterError as exc:
        raise ConfigError(str(exc)) from None


# ---------------------------------------------------------------------------------------- families
def _rot(a: float) -> np.ndarray:
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def _arc(start, heading, radius, angle, n_min=4):
    """Points of an arc from ``start`` leaving along ``heading``, turning by ``angle`` (sign: left +)."""
    n = max(n_min, int(math.ceil(abs(angle) / (math.pi / 36))) + 1)
    phi = np.linspace(0.0, angle, n)
    sgn = 1.0 if angle >= 0 else -1.0
    local = np.stack([radius * np.sin(np.abs(phi)), sgn * radius * (1 - np.cos(phi))], axis=1)
    return np.asarray(start) + local @ _rot(heading).T


def _line(start, heading, length, spacing=0.005):
    n = max(2, int(math.ceil(length / spacing)) + 1)
    r = np.linspace(0.0, length, n)
    return np.asarray(start) + r[:, None] * np.array([math.cos(heading), math.sin(heading)])


@dataclass(frozen=True)
class _Family:
    width: tuple[float, float] = _f((3e-3, 5e-3), "m", "channel width")
    heading: tuple[float, float] = _f((-math.pi, math.pi), "rad", "direction of the whole lumen (redrawn if it "
                                      "would not fit the travel)")
    extent: float = _f(0.055, "m", "walls stay within +-extent in x and y (the travel is +-60 mm)")

    def __post_init__(self) -> None:
        self.validate()

    def _check_common(self) -> None:
        from ..scenarios import _range

        _range(self, "width", 1e-6)
        lo, hi = self.heading
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise ParameterError(f"{type(self).__name__}.heading = {self.heading}: need finite low <= high")
        if not (math.isfinite(self.extent) and 0 < self.extent <= TRAVEL):
            raise ParameterError(f"{type(self).__name__}.extent = {self.extent} m: must be in (0, {TRAVEL}]")

    def _place(self, rng, paths, w, names=(), target=MAIN) -> Lumen:
        """Turn the paths by a drawn heading and centre their box on the origin; redraw the heading until the
        walls fit in +-extent."""
        allp = np.concatenate(paths)
        for _ in range(64):
            rot = _rot(rng.uniform(*self.heading))
            q = allp @ rot.T
            mid = 0.5 * (q.min(axis=0) + q.max(axis=0))
            if np.all(np.abs(q - mid) + 0.5 * w <= self.extent):
                moved = [p @ rot.T - mid for p in paths]
                return Lumen(centerline=_tuple(moved[0]), width=w, branches=tuple(
                    Branch(n, _tuple(p)) for n, p in zip(names, moved[1:])), target=target)
        raise ParameterError(f"{type(self).__name__}: a drawn lumen did not fit +-{self.extent} m at any of 64 "
                             "headings; shrink its ranges (radius, length, spacing)")


def _tuple(p: np.ndarray) -> tuple[tuple[float, float], ...]:
    return tuple((float(x), float(y)) for x, y in p)


@dataclass(frozen=True)
class StraightFamily(_Family):
    """A straight lumen along x, centred on the origin."""

    length: tuple[float, float] = _f((0.06, 0.1), "m", "length")
    heading: tuple[float, float] = _f((0.0, 0.0), "rad", "along x")

    def validate(self) -> None:
        from ..scenarios import _range

        self._check_common()
        _range(self, "length", 1e-3)

    def draw(self, rng: np.random.Generator) -> Lumen:
        w, L = rng.uniform(*self.width), rng.uniform(*self.length)
        return self._place(rng, [_line((0.0, 0.0), 0.0, L)], w)


@dataclass(frozen=True)
class ArcFamily(_Family):
    """A circular arc of radius R sweeping an angle (turning left or right)."""

    radius: tuple[float, float] = _f((0.015, 0.04), "m", "arc radius R")
    angle: tuple[float, float] = _f((math.pi / 3, math.pi), "rad", "swept angle")

    def validate(self) -> None:
        from ..scenarios import _range

        self._check_common()
        _range(self, "radius", 1e-4)
        _range(self, "angle", 1e-3)
        if self.radius[0] < 0.5 * self.width[1]:
            raise ParameterError(f"ArcFamily.radius low {self.radius[0]} m < w/2 of the widest lumen "
                                 f"{0.5 * self.width[1]} m: the inner wall would fold")

    def draw(self, rng: np.random.Generator) -> Lumen:
        w, R, a = rng.uniform(*self.width), rng.uniform(*self.radius), rng.uniform(*self.angle)
        a *= 1.0 if rng.random() < 0.5 else -1.0
        return self._place(rng, [_arc((0.0, 0.0), 0.0, R, a)], w)


@dataclass(frozen=True)
class SBendFamily(_Family):
    """y = A sin(pi x / spacing) over ``bends`` half-waves: bends ``spacing`` apart along the axis."""

    spacing: tuple[float, float] = _f((0.02, 0.035), "m", "distance between successive bends along the axis")
    amplitude: tuple[float, float] = _f((0.004, 0.01), "m", "lateral amplitude A")
    bends: tuple[int, int] = _f((2, 3), "-", "number of bends (half-waves)")

    def validate(self) -> None:
        from ..scenarios import _range

        self._check_common()
        _range(self, "spacing", 1e-3)
        _range(self, "amplitude")
        if not 1 <= self.bends[0] <= self.bends[1]:
            raise ParameterError(f"SBendFamily.bends = {self.bends}: need 1 <= low <= high")
        r_min = self.spacing[0] ** 2 / (math.pi**2 * max(self.amplitude[1], 1e-12))
        if r_min < 0.5 * self.width[1]:
            raise ParameterError(f"SBendFamily: the tightest bend (radius spacing^2 / (pi^2 A) = {r_min * 1e3:.3g} "
                                 f"mm) is below w/2 of the widest lumen; raise spacing or lower amplitude")

    def draw(self, rng: np.random.Generator) -> Lumen:
        w, sp, A = rng.uniform(*self.width), rng.uniform(*self.spacing), rng.uniform(*self.amplitude)
        n = int(rng.integers(self.bends[0], self.bends[1] + 1))
        A *= 1.0 if rng.random() < 0.5 else -1.0
        x = np.linspace(0.0, n * sp, 8 * n + 1)
        return self._place(rng, [np.stack([x, A * np.sin(math.pi * x / sp)], axis=1)], w)


@dataclass(frozen=True)
class SmoothFamily(_Family):
    """A random smooth curve: curvature kappa(s) a random 3-term Fourier series scaled to peak at
    u / min_radius (u ~ U(0.3, 1)), integrated to a heading and a curve; redrawn if its walls overlap."""

    length: tuple[float, float] = _f((0.06, 0.11), "m", "arc length")
    min_radius: tuple[float, float] = _f((0.01, 0.025), "m", "curvature radius bound (its minimum)")

    def validate(self) -> None:
        from ..scenarios import _range

        self._check_common()
        _range(self, "length", 1e-3)
        _range(self, "min_radius", 1e-4)
        if self.min_radius[0] < 0.6 * self.width[1]:
            raise ParameterError(f"SmoothFamily.min_radius low {self.min_radius[0]} m: keep it >= 0.6 w of the "
                                 "widest lumen (the spline may tighten bends slightly)")

    def draw(self, rng: np.random.Generator) -> Lumen:
        for _ in range(64):
            w, L, R = rng.uniform(*self.width), rng.uniform(*self.length), rng.uniform(*self.min_radius)
            s = np.linspace(0.0, L, 2001)
            g = sum(rng.normal() / k * np.sin(2 * math.pi * k * s / L + rng.uniform(0, 2 * math.pi))
                    for k in (1, 2, 3))
            kappa = g / np.max(np.abs(g)) * rng.uniform(0.3, 1.0) / R
            head = np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * np.diff(s))])
            dxy = np.stack([np.cos(head), np.sin(head)], axis=1)
            xy = np.concatenate([[[0.0, 0.0]], np.cumsum(0.5 * (dxy[1:] + dxy[:-1]) * np.diff(s)[:, None],
                                                          axis=0)])
            pts = xy[np.linspace(0, 2000, int(np.clip(round(L / 0.004), 8, 40)) + 1).astype(int)]  # ~4 mm apart
            try:
                return self._place(rng, [pts], w)
            except ParameterError:
                continue
        raise ParameterError("SmoothFamily: 64 draws in a row gave overlapping or oversized curves; shorten "
                             "length or raise min_radius")


@dataclass(frozen=True)
class YJunctionFamily(_Family):
    """A stem splitting at a junction into two daughters that leave tangent to it and turn away by arcs
    (the main turns by ``main_angle`` one way, the branch by ``branch_angle`` the other; the branch angle
    between them is their sum); the target is the main or the branch with equal probability."""

    stem: tuple[float, float] = _f((0.015, 0.03), "m", "length of the stem before the junction")
    main_angle: tuple[float, float] = _f((0.25, 0.7), "rad", "turn of the main daughter")
    branch_angle: tuple[float, float] = _f((0.25, 0.7), "rad", "turn of the branch (the other way)")
    bend_radius: tuple[float, float] = _f((0.012, 0.025), "m", "radius of the daughters' turning arcs")
    daughter: tuple[float, float] = _f((0.025, 0.04), "m", "arc length of each daughter")

    def validate(self) -> None:
        from ..scenarios import _range

        self._check_common()
        for name in ("stem", "main_angle", "branch_angle", "bend_radius", "daughter"):
            _range(self, name, 1e-4)
        if self.bend_radius[1] * max(self.main_angle[1], self.branch_angle[1]) > self.daughter[0]:
            raise ParameterError("YJunctionFamily: the turning arc (bend_radius x angle) can exceed the daughter's "
                                 "length; lengthen daughter or lower the angles")
        if self.bend_radius[0] < 0.5 * self.width[1]:
            raise ParameterError("YJunctionFamily.bend_radius low is below w/2 of the widest lumen")

    def draw(self, rng: np.random.Generator) -> Lumen:
        for _ in range(64):
            w, stem = rng.uniform(*self.width), rng.uniform(*self.stem)
            am, ab = rng.uniform(*self.main_angle), rng.uniform(*self.branch_angle)
            R, Ld = rng.uniform(*self.bend_radius), rng.uniform(*self.daughter)
            side = 1.0 if rng.random() < 0.5 else -1.0  # the main turns left (+1) or right
            target_branch = rng.random() < 0.5
            J = np.array([stem, 0.0])
            daughters = []
            for turn in (side * am, -side * ab):
                arc = _arc(J, 0.0, R, turn)
                h = turn
                daughters.append(np.concatenate([arc, _line(arc[-1], h, Ld - R * abs(turn))[1:]])
                                 if Ld - R * abs(turn) > 1e-4 else arc)
            main = np.concatenate([_line((0.0, 0.0), 0.0, stem)[:-1], daughters[0]])
            name = "left" if side < 0 else "right"
            try:
                return self._place(rng, [main, daughters[1]], w, (name,), name if target_branch else MAIN)
            except ParameterError:
                continue
        raise ParameterError("YJunctionFamily: 64 draws in a row were invalid; widen the angles or shorten the "
                             "daughters")


@dataclass(frozen=True)
class LumenFamilies:
    """Parameter ranges of every lumen family (a benchmark declares held-out ranges by replacing one)."""

    straight: StraightFamily = field(default_factory=StraightFamily)
    arc: ArcFamily = field(default_factory=ArcFamily)
    sbend: SBendFamily = field(default_factory=SBendFamily)
    smooth: SmoothFamily = field(default_factory=SmoothFamily)
    y_junction: YJunctionFamily = field(default_factory=YJunctionFamily)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            getattr(self, f.name).validate()


LUMEN_FAMILIES = tuple(f.name for f in dataclasses.fields(LumenFamilies))


def draw_lumen(family: str, rng: np.random.Generator, families: LumenFamilies | None = None,
               plant: PlantParams | None = None) -> Lumen:
    """One lumen of ``family`` drawn from ``rng`` (the same seed gives the same lumen), checked against
    ``plant``."""
    if family not in LUMEN_FAMILIES:
        raise ParameterError(f"unknown lumen family {family!r}; families: {LUMEN_FAMILIES}")
    fam = getattr(families or LumenFamilies(), family)
    return fam.draw(rng).check(plant)
