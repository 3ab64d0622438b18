"""Reference trajectories x*(t) as the kernels evaluate them: one row of floats per episode.

Row layout (``REFERENCE_FIELDS``)::

    offset | N_REF_COMPONENTS sines (amplitude, omega, phase) | N_SHAPES shapes (kind, p0, p1, p2, p3)

    x*(t) = offset + sum_k A_k sin(w_k t + p_k) + sum_j shape_j(t)

The sines are the paper's references (docs/model.md §1.14: x* = A sin(w t)) and their mixtures; the plant
advances them by an exact rotation recurrence on its substep grid. The shapes are the other kinds, each a
closed form with its speed (``SHAPE_KINDS``; unused slots have kind 0 and the first unused slot ends the
list):

* ``STEP``     (t0, T, D, -): minimum-jerk move of D metres starting at t0 and lasting T seconds,
  x = D (10 u^3 - 15 u^4 + 6 u^5), u = clip((t - t0) / T, 0, 1) (Flash & Hogan 1985). A sequence of
  steps with gaps between them is a point-to-point move with dwells.
* ``RAMP``     (t0, t1, v, tau): a transit at constant speed v between t0 and t1, entered and left along
  cubic smoothsteps of the speed lasting tau; it covers v (t1 - t0 - tau) metres (t1 - t0 >= 2 tau).
* ``CHIRP``    (A, w0, beta, p): A sin(p + w0 t + beta t^2 / 2), instantaneous frequency w0 + beta t.
* ``TRIANGLE`` (A, w, p, eps): the triangle wave A (2/pi) asin((1 - eps) sin(w t + p)) / c with
  c = (2/pi) asin(1 - eps), i.e. peak A, constant speed between reversals rounded off by eps.

Inside a frame the plant evaluates the shapes by the cubic Hermite interpolant of (x*, x*') at the frame's
two ends (exact for cubics; below 1e-8 m for every shape above at frame periods <= 1/25 s); the
observation evaluates them exactly. Sines do not go through the interpolant, so sine references give the
same numbers as before shapes existed.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..params import UserInputError

N_REF_COMPONENTS = 4  # sine slots
N_SHAPES = 8  # shape slots
SHAPE_WIDTH = 5  # kind + 4 parameters
SINE0 = 1  # first sine column
SHAPE0 = 1 + 3 * N_REF_COMPONENTS  # first shape column

NONE, STEP, RAMP, CHIRP, TRIANGLE = 0, 1, 2, 3, 4
SHAPE_KINDS = {"step": STEP, "ramp": RAMP, "chirp": CHIRP, "triangle": TRIANGLE}
SHAPE_PARAMS = {  # names of p0..p3 (units) per kind, for docs and error messages
    "step": ("t0 (s)", "duration (s)", "distance (m)", "-"),
    "ramp": ("t0 (s)", "t1 (s)", "speed (m/s)", "tau (s)"),
    "chirp": ("amplitude (m)", "omega0 (rad/s)", "beta (rad/s^2)", "phase (rad)"),
    "triangle": ("amplitude (m)", "omega (rad/s)", "phase (rad)", "eps (-)"),
}

REFERENCE_FIELDS = ("offset",) + tuple(
    f"{k}_{j}" for j in range(N_REF_COMPONENTS) for k in ("amplitude", "omega", "phase")) + tuple(
    f"shape{j}_{k}" for j in range(N_SHAPES) for k in ("kind", "p0", "p1", "p2", "p3"))
SINE_ONLY_WIDTH = SHAPE0  # rows of this length (the 0.1.0 layout) are accepted and padded


def empty_rows(n: int) -> np.ndarray:
    return np.zeros((n, len(REFERENCE_FIELDS)))


def as_row(values) -> np.ndarray:
    """A full reference row from a full row or a sines-only row (``offset`` + 4 x (A, w, p))."""
    v = np.asarray(values, dtype=float).reshape(-1)
    if v.size == SINE_ONLY_WIDTH:
        v = np.concatenate([v, np.zeros(len(REFERENCE_FIELDS) - v.size)])
    if v.size != len(REFERENCE_FIELDS):
        raise UserInputError(f"a reference row has {len(REFERENCE_FIELDS)} values (REFERENCE_FIELDS) or "
                         f"{SINE_ONLY_WIDTH} (offset and sines only), got {v.size}")
    if not np.all(np.isfinite(v)):
        raise UserInputError(f"reference row contains non-finite values: {v.tolist()}")
    kinds = v[SHAPE0::SHAPE_WIDTH]
    if not np.all(np.isin(kinds, list(range(5)))):
        raise UserInputError(f"reference shape kinds must be 0 (none) or {SHAPE_KINDS}, got {kinds.tolist()}")
    return v


@nb.njit(cache=True, inline="always")
def _smooth_integral(s, tau):
    """int_0^s S(u / tau) du with S the cubic smoothstep (0 before 0, 1 after tau)."""
    if s <= 0.0:
        return 0.0
    if s >= tau:
        return 0.5 * tau + (s - tau)
    u = s / tau
    return tau * (u * u * u - 0.5 * u * u * u * u)


@nb.njit(cache=True, inline="always")
def _smoothstep(s, tau):
    if s <= 0.0:
        return 0.0
    if s >= tau:
        return 1.0
    u = s / tau
    return u * u * (3.0 - 2.0 * u)


@nb.njit(cache=True)
def shape_at(kind, p0, p1, p2, p3, t):
    """(x, x') of one shape at time t."""
    if kind == STEP:
        if t <= p0:
            return 0.0, 0.0
        u = (t - p0) / p1
        if u >= 1.0:
            return p2, 0.0
        u2 = u * u
        return p2 * u2 * u * (10.0 - 15.0 * u + 6.0 * u2), p2 / p1 * 30.0 * u2 * (1.0 - 2.0 * u + u2)
    if kind == RAMP:
        x = p2 * (_smooth_integral(t - p0, p3) - _smooth_integral(t - (p1 - p3), p3))
        v = p2 * (_smoothstep(t - p0, p3) - _smoothstep(t - (p1 - p3), p3))
        return x, v
    if kind == CHIRP:
        ph = p3 + p1 * t + 0.5 * p2 * t * t
        return p0 * math.sin(ph), p0 * (p1 + p2 * t) * math.cos(ph)
    if kind == TRIANGLE:
        k = 1.0 - p3
        c = (2.0 / math.pi) * math.asin(k)
        ph = p1 * t + p2
        s = k * math.sin(ph)
        x = p0 * (2.0 / math.pi) * math.asin(s) / c
        v = p0 * (2.0 / math.pi) * k * p1 * math.cos(ph) / (c * math.sqrt(max(1.0 - s * s, 1e-300)))
        return x, v
    return 0.0, 0.0


@nb.njit(cache=True)
def shapes_at(row, t):
    """(x, x') of the sum of a row's shapes."""
    x = 0.0
    v = 0.0
    for j in range(N_SHAPES):
        c = SHAPE0 + SHAPE_WIDTH * j
        kind = int(row[c])
        if kind == NONE:
            break
        a, b = shape_at(kind, row[c + 1], row[c + 2], row[c + 3], row[c + 4], t)
        x += a
        v += b
    return x, v


@nb.njit(cache=True)
def reference_at(row, t):
    """x*(t), x*'(t) of one reference row (exact)."""
    x = row[0]
    v = 0.0
    for j in range(N_REF_COMPONENTS):
        a = row[SINE0 + 3 * j]
        if a != 0.0:
            w = row[SINE0 + 1 + 3 * j]
            ph = w * t + row[SINE0 + 2 + 3 * j]
            x += a * math.sin(ph)
            v += a * w * math.cos(ph)
    if row[SHAPE0] != NONE:
        xs, vs = shapes_at(row, t)
        x += xs
        v += vs
    return x, v


@nb.njit(cache=True)
def _values(row, ts, x, v):
    for k in range(ts.shape[0]):
        x[k], v[k] = reference_at(row, ts[k])


def reference_values(row, t) -> tuple[np.ndarray, np.ndarray]:
    """x*(t), x*'(t) at an array of times (for plots, bounds and tests)."""
    r = as_row(row)
    ts = np.ascontiguousarray(t, dtype=float).reshape(-1)
    x, v = np.empty_like(ts), np.empty_like(ts)
    _values(r, ts, x, v)
    return x, v
