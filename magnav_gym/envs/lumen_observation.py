"""Path-frame observation features of MagNav-Lumen (issue 23 item 6; docs/model.md §7, "Observation features").

What the lumen ahead looks like from the MO, computed from the camera's x-y of the MO, the reference's arc
length s* along the target path and the lumen's kernel arrays (``lumen_geometry.LumenArrays``), for a batch of
envs, allocation-free (one numba kernel writes into a caller's buffer).

Two closest-point queries per env (``lumen_geometry.lumen_closest``, each starting from the env's previous
segment, kept in ``LumenObserver.track``):

* on the **route** (the target path: the main up to the target branch's junction, then the branch; resampled
  as ``LumenArrays.target_*``): s_t and d_t, the MO's arc length and signed cross-track distance (+ left of
  the route). The **path frame** has its origin at the route point p(s_t), its first axis the route's unit
  tangent t(s_t) (the samples' tangents interpolated linearly and renormalised, as ``path_point``: continuous
  in s) and its second n = (-t_y, t_x) (left).
* on the **whole lumen** (every path): the walls. wall_left = w/2 - d and wall_right = w/2 + d of the nearest
  centreline (the lumen's walls are the union of its paths' channels), and which path that is. With
  ``walls: route`` the wall entries are w/2 -+ d_t instead: the route's own channel, open beyond its ends, as a
  plant that has the target path's channel only (lumen_plant today) walls the MO in.

Features (``PathLayout``; SI values, the env divides by ``scales``): e_along = s* - s_t; e_cross = d_t;
ref_along, ref_across = the reference point p(s*) minus the MO, in the path frame; wall_left, wall_right;
to_end = the route's length - s_t; on_route = 1 when the nearest centreline is on the route (0: the MO is in
another branch, or past the junction on the main when the target is a branch); fork_dist, fork_side = the next
fork on the route (a junction where another path leaves): s_J - s_t and the side the route takes there (+1 the
left one of the two, -1 the right), while the MO is within ``fork_range`` before the junction and not yet past
its carina (the branch's first sample w from the main: after it the channels have parted), else
(``fork_range``, 0); then per look-ahead distance L of ``lookahead``: dir_cos_L, dir_sin_L = cos and sin of the
route's heading at s_t + L relative to t(s_t) (left turn: sin > 0; left out at L = 0, where they are 1 and 0)
and curv_L = the route's signed curvature there (1/m, + left; linear between samples); look-ahead points beyond
the route's end take its end. Last, heading_cos, heading_sin = t(s_t) in the world frame.

Why the look-ahead directions are relative to the local tangent: everything but the last two entries is then
invariant under a rotation of the whole scene about z (tested to 1e-9), so a policy sees a left bend as the
same thing whichever way the lumen lies; the world-frame heading is given once, since the actions (magnet x,
y and yaw) are in the world frame and a policy needs the path frame's orientation to turn its intentions into
them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from ..params import ParameterError, UserInputError
from ..physics.lumen_geometry import LumenArrays, _path_of, lumen_closest, path_point
from .spaces import LENGTH_SCALE, OBS_BOUND, OFFSET_SCALE

CROSS_SCALE = 0.002  # m: observation unit of cross-track error and wall distances (w/2 is 1.5-2.5 mm)
WALLS = ("lumen", "route")
CURVATURE_SCALE = 100.0  # 1/m: observation unit of curvature (radius 10 mm = 1)
# the threaded feature kernel from this many envs: ~1 us per env serially, so a 1024-env batch is one short call
# (~1 ms) that a preempted worker thread on the shared 2-core machine made 10x slower threaded (measured,
# benchmarks/bench_lumen_env.py); the serial kernel up to here
FEATURES_PARALLEL_THRESHOLD = 8192


def _f(default, unit, doc=""):
    return field(default=default, metadata={"unit": unit, "doc": doc})


@dataclass(frozen=True)
class PathObservationParams:
    """Which look-ahead distances the path-frame features sample, and how far ahead a fork is announced."""

    lookahead: tuple[float, ...] = _f((0.0, 0.002, 0.005, 0.01), "m", "arc lengths ahead of the MO's route "
                                      "point where the route's direction and curvature are observed")
    fork_range: float = _f(0.02, "m", "a fork on the route is announced this far before its junction")
    walls: str = _f("lumen", "-", "'lumen': wall distances from the nearest centreline of any path (the union of "
                    "the channels); 'route': from the route's own channel, open-ended (the walls of a plant that "
                    "has the target path's channel only)")

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        la = self.lookahead
        if not la or any(not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v)
                         or not 0.0 <= v <= 0.1 for v in la):
            raise ParameterError(f"observation lookahead = {la!r}: give one or more distances in metres in "
                                 "[0, 0.1] (e.g. [0, 0.002, 0.005, 0.01]; did you pass millimetres?)")
        if any(b <= a for a, b in zip(la, la[1:])):
            raise ParameterError(f"observation lookahead = {la!r}: give the distances in increasing order, "
                                 "each once")
        if self.walls not in WALLS:
            raise ParameterError(f"observation walls = {self.walls!r}: must be one of {WALLS}")
        fr = self.fork_range
        if not (isinstance(fr, (int, float)) and math.isfinite(fr) and 0.0 < fr <= 0.2):
            raise ParameterError(f"observation fork_range = {fr!r} m: must be in (0, 0.2] m")


def _mm(v: float) -> str:
    return f"{v * 1e3:g}mm"


class PathLayout:
    """Names, units, scales, physical bounds and groups of the path-frame features, in kernel order.

    ``names``, ``units``, ``docs`` (tuples), ``scales`` (obs = value / scale), ``bounds`` ((n, 2) physical
    [low, high], +-inf where unbounded), ``index[name]``, ``slices[group]`` (groups: tracking, walls, route,
    lookahead, heading), ``invariant`` (bool (n,): unchanged by a rotation of the scene about z)."""

    def __init__(self, p: PathObservationParams | None = None):
        p = p or PathObservationParams()
        inf = math.inf
        of = "nearest centreline" if p.walls == "lumen" else "route"
        rows = {
            "tracking": [
                ("e_along", "m", OFFSET_SCALE, (-inf, inf), "s* - s: the reference's arc length minus the MO's"),
                ("e_cross", "m", CROSS_SCALE, (-inf, inf), "the MO's signed distance from the route (+ left)"),
                ("ref_along", "m", OFFSET_SCALE, (-inf, inf), "reference point - MO, along the route tangent"),
                ("ref_across", "m", OFFSET_SCALE, (-inf, inf), "reference point - MO, to the left of it"),
            ],
            "walls": [
                ("wall_left", "m", CROSS_SCALE, (-inf, inf), f"w/2 - d of the {of} (< 0: outside)"),
                ("wall_right", "m", CROSS_SCALE, (-inf, inf), f"w/2 + d of the {of}"),
            ],
            "route": [
                ("to_end", "m", LENGTH_SCALE, (0.0, inf), "route length - s: distance left to its end"),
                ("on_route", "-", 1.0, (0.0, 1.0), "1: the nearest centreline is on the route; 0: another branch"),
                ("fork_dist", "m", OFFSET_SCALE, (-inf, p.fork_range),
                 f"s_J - s of the next fork (fork_range = {p.fork_range:g} m when none)"),
                ("fork_side", "-", 1.0, (-1.0, 1.0), "+1 / -1: the route takes the left / right path there; 0: none"),
            ],
            "lookahead": [],
            "heading": [
                ("heading_cos", "-", 1.0, (-1.0, 1.0), "route tangent at the MO, world x component (not invariant)"),
                ("heading_sin", "-", 1.0, (-1.0, 1.0), "route tangent at the MO, world y component (not invariant)"),
            ],
        }
        for L in p.lookahead:
            if L > 0:
                rows["lookahead"] += [
                    (f"dir_cos_{_mm(L)}", "-", 1.0, (-1.0, 1.0), f"cos of the route's turn over {_mm(L)} ahead"),
                    (f"dir_sin_{_mm(L)}", "-", 1.0, (-1.0, 1.0), f"sin of it (+ turning left)"),
                ]
            rows["lookahead"].append((f"curv_{_mm(L)}", "1/m", CURVATURE_SCALE, (-inf, inf),
                                      f"route curvature {_mm(L)} ahead (+ left)"))
        self.params = p
        self.lookahead = np.asarray(p.lookahead, dtype=np.float64)
        flat, self.slices = [], {}
        for g, rs in rows.items():
            self.slices[g] = slice(len(flat), len(flat) + len(rs))
            flat += rs
        self.names = tuple(r[0] for r in flat)
        self.units = tuple(r[1] for r in flat)
        self.scales = np.array([r[2] for r in flat])
        self.inv_scales = 1.0 / self.scales
        self.bounds = np.array([r[3] for r in flat], dtype=np.float64)
        self.docs = tuple(r[4] for r in flat)
        self.index = {n: i for i, n in enumerate(self.names)}
        self.invariant = np.ones(len(flat), dtype=bool)
        self.invariant[self.slices["heading"]] = False

    def __len__(self) -> int:
        return len(self.names)

    def table(self, first: int = 0) -> str:
        """A Markdown table of the entries (Num from ``first``) for an env docstring."""
        lines = ["| Num | Name | Meaning | Unit | Scale |", "|-----|------|---------|------|-------|"]
        for j, (n, u, s, d) in enumerate(zip(self.names, self.units, self.scales, self.docs)):
            lines.append(f"| {first + j} | {n} | {d} | {u} | {s:g} |")
        return "\n".join(lines)


# --------------------------------------------------------------------------------------------- kernel
@nb.njit(cache=True, inline="always")
def _interp(values, ds, n, s):
    f = s / ds
    if f <= 0.0:
        return values[0]
    i = int(f)
    if i >= n - 1:
        return values[n - 1]
    a = f - i
    return values[i] + a * (values[i + 1] - values[i])


@nb.njit(cache=True)
def _refine(tp, tt, ds, m, seg, x, y):
    """(s, d, t_x, t_y): the foot of (x, y) on the route where the interpolated tangent t(u) (as ``path_point``)
    is perpendicular to it, starting from the nearest segment ``seg`` (at most two moves to a neighbour).
    The segment's own perpendicular foot errs by up to |d| ds |kappa| / 2 along s and jumps between segments;
    this one errs by O(ds^2) and is continuous."""
    i = min(max(seg, 0), m - 2)
    u = 0.0
    for _ in range(3):
        ax, ay = tp[i, 0], tp[i, 1]
        dx, dy = tp[i + 1, 0] - ax, tp[i + 1, 1] - ay
        t0x, t0y = tt[i, 0], tt[i, 1]
        gx, gy = tt[i + 1, 0] - t0x, tt[i + 1, 1] - t0y
        wx, wy = x - ax, y - ay
        a = -(dx * gx + dy * gy)  # f(u) = (w - u d) . (t0 + u g) = a u^2 + b u + c
        b = wx * gx + wy * gy - (dx * t0x + dy * t0y)
        c = wx * t0x + wy * t0y
        u = c / (dx * t0x + dy * t0y)
        for _ in range(3):
            u -= (a * u * u + b * u + c) / (2.0 * a * u + b)
        if u < 0.0 and i > 0:
            i -= 1
        elif u > 1.0 and i < m - 2:
            i += 1
        else:
            break
    u = min(max(u, 0.0), 1.0)
    px, py = tp[i, 0] + u * (tp[i + 1, 0] - tp[i, 0]), tp[i, 1] + u * (tp[i + 1, 1] - tp[i, 1])
    tx, ty = tt[i, 0] + u * (tt[i + 1, 0] - tt[i, 0]), tt[i, 1] + u * (tt[i + 1, 1] - tt[i, 1])
    nrm = math.sqrt(tx * tx + ty * ty)
    tx, ty = tx / nrm, ty / nrm
    return (i + u) * ds, tx * (y - py) - ty * (x - px), tx, ty


@nb.njit(cache=True, inline="always")
def _put(out, r, j, v, inv, clip):
    x = v * inv[j]
    out[r, j] = min(max(x, -clip), clip)


@nb.njit(cache=True)
def _row(out, r, inv, clip, x, y, s_star, track, i, k, pts, ss, pstart, npath, jc, jr, jw, hw,
         tpts, ttan, tkap, ts, nt, tds, tlen, tpath, tleave, tps, fork_s, fork_end, fork_side, nfork,
         e2, e1, e3, look, fork_range, route_walls):
    P = npath[k]
    sl, dl, segl, left, right = lumen_closest(pts[k], ss[k], pstart[k, :P + 1], jc[k, :P - 1], jr[k, :P - 1],
                                              jw[k, :P - 1], hw[k], x, y, track[i, 0])
    track[i, 0] = segl
    kl = _path_of(pstart[k, :P + 1], segl)
    m = nt[k]
    tp, tt = tpts[k, :m], ttan[k, :m]
    if tpath[k] == 0 and kl == 0:  # the route is the main's own samples (checked in _write): same segment
        segt = segl
    else:
        _, _, segt, _, _ = lumen_closest(tp, ts[k, :m], tps[k], e2, e1, e3, hw[k], x, y, track[i, 1])
    track[i, 1] = segt
    st, dt, tx, ty = _refine(tp, tt, tds[k], m, segt, x, y)
    rx, ry, _, _ = path_point(tp, tt, tds[k], s_star)
    ex, ey = rx - x, ry - y
    _put(out, r, 0, s_star - st, inv, clip)
    _put(out, r, 1, dt, inv, clip)
    _put(out, r, 2, tx * ex + ty * ey, inv, clip)
    _put(out, r, 3, tx * ey - ty * ex, inv, clip)
    if route_walls:
        left, right = hw[k] - dt, hw[k] + dt
    _put(out, r, 4, left, inv, clip)
    _put(out, r, 5, right, inv, clip)
    _put(out, r, 6, max(tlen[k] - st, 0.0), inv, clip)
    on = kl == tpath[k] or (kl == 0 and sl <= tleave[k])
    _put(out, r, 7, 1.0 if on else 0.0, inv, clip)
    fd, fs = fork_range, 0.0
    for f in range(nfork[k]):
        if st < fork_end[k, f]:
            if fork_s[k, f] - st <= fork_range:
                fd, fs = fork_s[k, f] - st, fork_side[k, f]
            break
    _put(out, r, 8, fd, inv, clip)
    _put(out, r, 9, fs, inv, clip)
    j = 10
    for q in range(look.shape[0]):
        sq = st + look[q]
        if look[q] > 0.0:
            _, _, ax, ay = path_point(tp, tt, tds[k], sq)
            _put(out, r, j, tx * ax + ty * ay, inv, clip)
            _put(out, r, j + 1, tx * ay - ty * ax, inv, clip)
            j += 2
        _put(out, r, j, _interp(tkap[k], tds[k], m, sq), inv, clip)
        j += 1
    _put(out, r, j, tx, inv, clip)
    _put(out, r, j + 1, ty, inv, clip)


@nb.njit(cache=True)
def _first_bad(xy, s_star, envs):
    for r in range(envs.shape[0]):
        i = envs[r]
        if not (np.isfinite(xy[i, 0]) and np.isfinite(xy[i, 1]) and np.isfinite(s_star[i])):
            return r
    return -1


@nb.njit(cache=True)
def path_features_serial(out, inv, clip, xy, s_star, track, envs, slot, pts, ss, pstart, npath, jc, jr, jw, hw,
                         tpts, ttan, tkap, ts, nt, tds, tlen, tpath, tleave, tps, fork_s, fork_end, fork_side,
                         nfork, e2, e1, e3, look, fork_range, route_walls):
    """Row r of ``out`` (a view starting at the block's first column) gets the features of env envs[r]."""
    for r in range(envs.shape[0]):
        i = envs[r]
        _row(out, r, inv, clip, xy[i, 0], xy[i, 1], s_star[i], track, i, slot[i], pts, ss, pstart, npath, jc, jr,
             jw, hw, tpts, ttan, tkap, ts, nt, tds, tlen, tpath, tleave, tps, fork_s, fork_end, fork_side, nfork,
             e2, e1, e3, look, fork_range, route_walls)


@nb.njit(cache=True, parallel=True)
def path_features_parallel(out, inv, clip, xy, s_star, track, envs, slot, pts, ss, pstart, npath, jc, jr, jw,
                           hw, tpts, ttan, tkap, ts, nt, tds, tlen, tpath, tleave, tps, fork_s, fork_end,
                           fork_side, nfork, e2, e1, e3, look, fork_range, route_walls):
    for r in nb.prange(envs.shape[0]):
        i = envs[r]
        _row(out, r, inv, clip, xy[i, 0], xy[i, 1], s_star[i], track, i, slot[i], pts, ss, pstart, npath, jc, jr,
             jw, hw, tpts, ttan, tkap, ts, nt, tds, tlen, tpath, tleave, tps, fork_s, fork_end, fork_side, nfork,
             e2, e1, e3, look, fork_range, route_walls)


# ----------------------------------------------------------------------------------------- the forks
def route_forks(a: LumenArrays) -> np.ndarray:
    """(F, 3) rows (s_J, s_J + carina, side) of the forks on the route, by s_J: every branch that leaves the
    main before the target's junction (the route stays on the main there) and the target branch itself. The
    carina is the arc length along the branch to its first sample w from the main; side = +1 when the route
    takes the left of the two paths there, -1 the right."""
    ps, tp, w = a.path_start, a.target_path, 2.0 * a.half_width
    main, mtan = a.points[ps[0]:ps[1]], a.tangents[ps[0]:ps[1]]
    rows = []
    for j in range(1, len(ps) - 1):
        if tp != 0 and j != tp and a.s0[j] >= a.s0[tp]:
            continue  # leaves the main after the route has left it
        b = a.points[ps[j]:ps[j + 1]]
        dist = np.hypot(b[:, None, 0] - main[None, :, 0], b[:, None, 1] - main[None, :, 1])
        apart = dist.min(axis=1) >= w
        first = int(np.argmax(apart)) if apart.any() else len(b) - 1
        q, n = b[first], int(np.argmin(dist[first]))
        t, e = mtan[n], b[first] - main[n]
        branch_side = 1.0 if t[0] * e[1] - t[1] * e[0] > 0 else -1.0
        rows.append((a.s0[j], a.s0[j] + first * a.ds[j], branch_side if j == tp else -branch_side))
    rows.sort()
    return np.asarray(rows, dtype=np.float64).reshape(-1, 3)


# -------------------------------------------------------------------------------------- the observer
_SLOT_ARRAYS = {  # name: (trailing shape as capacity keys, dtype)
    "pts": (("m", 2), np.float64), "ss": (("m",), np.float64), "pstart": (("p1",), np.int64),
    "jc": (("j", 2), np.float64), "jr": (("j",), np.float64), "jw": (("j", "p", 2), np.int64),
    "tpts": (("t", 2), np.float64), "ttan": (("t", 2), np.float64), "tkap": (("t",), np.float64),
    "ts": (("t",), np.float64), "fork_s": (("f",), np.float64), "fork_end": (("f",), np.float64),
    "fork_side": (("f",), np.float64),
}
_SLOT_SCALARS = {"npath": np.int64, "hw": np.float64, "nt": np.int64, "tds": np.float64, "tlen": np.float64,
                 "tpath": np.int64, "tleave": np.float64, "nfork": np.int64}


def _needs(a: LumenArrays) -> dict[str, int]:
    P = len(a.path_start) - 1
    return {"m": len(a.points), "p1": P + 1, "p": P, "j": max(P - 1, 1), "t": len(a.target_points),
            "f": max(P - 1, 1)}


class LumenObserver:
    """The path-frame features of N envs, each on one of K lumens (``slot[i]``: env i's lumen).

    ``lumens``: one ``LumenArrays`` (every env on it) or a sequence of K (K = N: one per env, or K = 1).
    ``compute(xy, s_star, out)`` fills ``out`` ((rows, >= col0 + len(layout)), float32 or float64); ``track``
    ((N, 2) int64) holds each env's previous segments (lumen, route); ``reset(envs)`` forgets them (call it when
    an env's MO jumps, e.g. at reset); ``set_lumen(k, arrays)`` replaces lumen k (growing the storage if it is
    larger) and resets the envs on it."""

    def __init__(self, lumens: LumenArrays | Sequence[LumenArrays], n_envs: int | None = None,
                 params: PathObservationParams | None = None):
        ls = [lumens] if isinstance(lumens, LumenArrays) else list(lumens) if isinstance(lumens, Sequence) else []
        if not ls or not all(isinstance(a, LumenArrays) for a in ls):
            raise UserInputError("LumenObserver: give a LumenArrays (Lumen.arrays()) or a sequence of them")
        n = len(ls) if n_envs is None else int(n_envs)
        if n < 1 or len(ls) not in (1, n):
            raise UserInputError(f"LumenObserver: {len(ls)} lumens for {n} envs; give one lumen, or one per env")
        self.layout = PathLayout(params)
        self.num_envs = n
        self.slot = np.zeros(n, dtype=np.int64) if len(ls) == 1 else np.arange(n, dtype=np.int64)
        self.track = np.full((n, 2), -1, dtype=np.int64)
        self._all = np.arange(n, dtype=np.int64)
        self._cap = {key: max(_needs(a)[key] for a in ls) for key in ("m", "p1", "p", "j", "t", "f")}
        self._alloc(len(ls))
        self._e2, self._e1, self._e3 = np.zeros((0, 2)), np.zeros(0), np.zeros((0, 1, 2), dtype=np.int64)
        self._tps = np.zeros((len(ls), 2), dtype=np.int64)
        self._ones = np.ones(len(self.layout))
        for k, a in enumerate(ls):
            self._write(k, a)

    def _alloc(self, K: int, old: dict | None = None) -> None:
        for name, (shape, dt) in _SLOT_ARRAYS.items():
            arr = np.zeros((K,) + tuple(self._cap[c] if isinstance(c, str) else c for c in shape), dtype=dt)
            if name == "jw":
                arr[..., 1] = -1  # empty windows
            if old is not None:
                src = old[name]
                arr[(slice(None),) + tuple(slice(0, d) for d in src.shape[1:])] = src
            setattr(self, "_" + name, arr)
        if old is None:
            for name, dt in _SLOT_SCALARS.items():
                setattr(self, "_" + name, np.zeros(K, dtype=dt))

    def _write(self, k: int, a: LumenArrays) -> None:
        need = _needs(a)
        if any(need[c] > self._cap[c] for c in need):
            old = {name: getattr(self, "_" + name) for name in _SLOT_ARRAYS}
            self._cap = {c: max(self._cap[c], need[c]) for c in need}
            self._alloc(len(self._hw), old)
        P, m, mt = len(a.path_start) - 1, len(a.points), len(a.target_points)
        self._pts[k, :m], self._ss[k, :m] = a.points, a.s
        self._pstart[k, :P + 1] = a.path_start
        self._jw[k] = (0, -1)
        if P > 1:
            self._jc[k, :P - 1], self._jr[k, :P - 1] = a.junction_center, a.junction_radius
            self._jw[k, :P - 1, :P] = a.junction_window
        self._tpts[k, :mt], self._ttan[k, :mt], self._tkap[k, :mt] = (a.target_points, a.target_tangents,
                                                                       a.target_curvature)
        self._ts[k, :mt] = np.arange(mt) * a.target_ds
        main = slice(int(a.path_start[0]), int(a.path_start[1]))
        if a.target_path == 0 and not (np.array_equal(a.target_points, a.points[main])
                                       and np.array_equal(a.target_tangents, a.tangents[main])):
            raise UserInputError("LumenObserver: the target path 'main' is not sampled as the main centreline; "
                                 "build the arrays with Lumen.arrays()")
        forks = route_forks(a)
        nf = len(forks)
        self._fork_s[k, :nf], self._fork_end[k, :nf], self._fork_side[k, :nf] = forks.T
        self._tps[k] = 0, mt
        for name, v in (("npath", P), ("hw", a.half_width), ("nt", mt), ("tds", a.target_ds),
                        ("tlen", a.target_length), ("tpath", a.target_path), ("nfork", nf),
                        ("tleave", math.inf if a.target_path == 0 else a.s0[a.target_path])):
            getattr(self, "_" + name)[k] = v

    def set_lumen(self, k: int, arrays: LumenArrays) -> None:
        if not isinstance(arrays, LumenArrays):
            raise UserInputError("LumenObserver.set_lumen: give a LumenArrays (Lumen.arrays())")
        if not 0 <= k < len(self._hw):
            raise UserInputError(f"LumenObserver.set_lumen: lumen slot {k} out of range 0..{len(self._hw) - 1}")
        self._write(k, arrays)
        self.track[self.slot == k] = -1

    def reset(self, envs=None) -> None:
        self.track[slice(None) if envs is None else envs] = -1

    def compute(self, xy: np.ndarray, s_star: np.ndarray, out: np.ndarray | None = None, *, envs=None,
                col0: int = 0, scaled: bool = False) -> np.ndarray:
        """Features of the envs ``envs`` (default all) into ``out[r, col0:col0 + len(layout)]`` for env envs[r].

        xy (N, 2) the MO's measured position (m, world frame), s_star (N,) the reference's arc length on the
        route (m); float64 C-contiguous arrays are used without a copy. ``scaled``: write value / scale
        clipped to +-10 (the env's observation units) instead of SI values. Non-finite xy or s* raise
        ``UserInputError`` before anything is written."""
        xy = np.ascontiguousarray(xy, dtype=np.float64)
        s_star = np.ascontiguousarray(s_star, dtype=np.float64)
        n = self.num_envs
        if xy.shape != (n, 2) or s_star.shape != (n,):
            raise UserInputError(f"LumenObserver.compute: xy must be ({n}, 2) and s_star ({n},), got {xy.shape} "
                                 f"and {s_star.shape}")
        envs = self._all if envs is None else np.ascontiguousarray(envs, dtype=np.int64)
        nf = len(self.layout)
        if out is None:
            out = np.empty((len(envs), col0 + nf))
        if out.ndim != 2 or out.shape[0] != len(envs) or out.shape[1] < col0 + nf:
            raise UserInputError(f"LumenObserver.compute: out must have {len(envs)} rows and >= {col0 + nf} "
                                 f"columns, got {out.shape}")
        bad = _first_bad(xy, s_star, envs)
        if bad >= 0:
            i = int(envs[bad])
            raise UserInputError(f"LumenObserver.compute: env {i} has a non-finite MO position {xy[i].tolist()} "
                                 f"or reference arc length {float(s_star[i])!r}; give finite values in metres")
        self._run(xy, s_star, out, envs, col0, scaled)
        return out

    def compute_unchecked(self, xy: np.ndarray, s_star: np.ndarray, out: np.ndarray, envs: np.ndarray,
                          col0: int) -> None:
        """``compute(xy, s_star, out, envs=envs, col0=col0, scaled=True)`` without its checks, for an env's hot
        path: xy (N, 2) and s_star (N,) float64 C-contiguous and finite at ``envs`` (int64), ``out`` float64
        with len(envs) rows."""
        self._run(xy, s_star, out, envs, col0, True)

    def _run(self, xy, s_star, out, envs, col0, scaled) -> None:
        nf = len(self.layout)
        kernel = path_features_parallel if len(envs) >= FEATURES_PARALLEL_THRESHOLD else path_features_serial
        kernel(out[:, col0:col0 + nf], self.layout.inv_scales if scaled else self._ones,
               OBS_BOUND if scaled else math.inf, xy, s_star, self.track, envs, self.slot, self._pts, self._ss,
               self._pstart, self._npath, self._jc, self._jr, self._jw, self._hw, self._tpts, self._ttan,
               self._tkap, self._ts, self._nt, self._tds, self._tlen, self._tpath, self._tleave, self._tps,
               self._fork_s, self._fork_end, self._fork_side, self._nfork, self._e2, self._e1, self._e3,
               self.layout.lookahead, float(self.layout.params.fork_range),
               self.layout.params.walls == "route")


def path_features(arrays: LumenArrays, xy, s_star, params: PathObservationParams | None = None) -> np.ndarray:
    """One-shot features (n, len(PathLayout(params))) in SI of points xy (n, 2) on one lumen, each with its s*
    (n,) or one s* for all (a fresh global search per point)."""
    xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
    s = np.broadcast_to(np.asarray(s_star, dtype=np.float64), (len(xy),))
    return LumenObserver(arrays, len(xy), params).compute(xy, s)
