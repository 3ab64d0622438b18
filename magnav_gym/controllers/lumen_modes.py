"""Scripted baselines of MagNav-Lumen (issue 23 item 7): the paper's three modes generalised to the path, with
SB3's ``predict(obs, state, episode_start, deterministic)`` protocol on the env's observation, batch-first (obs
(n, d) -> actions (n, 4); a single (d,) observation gives one (4,) action). They see only the observation.

``LumenMode1``: the paper's mode 1 on the path. The magnet goes under the reference point with a PI correction
of the 2-D error (the 1-D mode 1's law per axis, its gains ``configs/controllers/mode1.yaml``: k_p = 1,
k_i = 0.5 1/s):

    (x_m, y_m)_ref = p* + k_p e + k_i sum e T_c,    e = p* - p_cam
    theta_ref      = 0                                 (the 1-D mode 1's tilt)
    psi_ref        = the route's heading at the MO (heading_cos, heading_sin), or that + pi, whichever is
                     nearer the yaw encoder (a cuboid turned by pi about its magnetisation axis is itself: at
                     theta = 0 both poses are one, so the yaw never unwinds a whole turn), within the yaw range

and the E8 rate limits of the 1-D controllers around the encoders (0.12 m/s per axis, 8 rad/s).

``LumenMode2`` and ``LumenMode3``: the 1-D modes 2 and 3 (``controllers/modes.py``, docs/model.md §5.3-5.4)
in the route's path frame at the MO: t = (heading_cos, heading_sin), n = (-t_y, t_x) (+ left). The magnet is
yawed along t and everything along t is the 1-D controller with the 1-D force map (the plant's table at zero
cross offset, which the 2-D table equals to 2.5e-10 N on the 58 deg branch; the 2-D plant reproduces the
1-D one in a straight lumen):

    p^, v^          Savitzky-Golay (E2) of the camera's x and y;  e = e_along - (p^ - p_cam).t,
                    d = e_cross + (p^ - p_cam).n  (along- and cross-track errors of the smoothed MO)
    F^              the 2-D force table at the MO from the magnet's encoders (E4); F^_t = F^.t,
                    N^ = W - F^_z
    F_t,cmd         R_x and R_Fx of the 1-D mode (E6-E7, the same gains, feed-forward and saturation) on e,
                    v*.t - v^.t, F^_t and N^
    mode 2          u* = Phi^-1(F_t,cmd) on the usable branch at the fixed tilt theta_2 (58 deg: its peak load
                    is the 1-D n_target 1.9 uN), theta* = theta_2
    mode 3          (u*, theta*) = the 1-D inverse problem (``inverse.solve_window``: F_x = F_t,cmd with the
                    load constraint w_N max(0, N - N*)^2, N <= N_max, stability, smoothness and rate window)
    cross-track     F_n* = sat(-k_cross d, +-f_cross_max), and the magnet's offset across the path
                    v* = -F_n* / c_v, clipped to +-offset_max, with c_v = -dF_v/dv > 0 the table's lateral
                    stiffness at (u*, theta*) (every usable pose pulls the MO towards the tilt plane,
                    18-65 nN/mm at 1 mm)
    setpoints       (x_m, y_m) = p^ - u* t - v* n,  psi = psi*,  theta = c theta*

The yaw: the cuboid at (psi + pi, -theta) is the cuboid at (psi, theta), so psi* is the heading (c = +1) or the
heading + pi (c = -1, the tilt then negated): physically one magnet, and the force in the path frame is the
1-D map's. psi* follows the heading continuously with its c; when it would leave the yaw range it turns by pi
and c flips (a re-orientation, below; ``turned`` tells, the tables count them). At an episode start (where
theta = 0 and the yaw is free) c is chosen from the turn the route makes ahead (atan2(dir_sin_L, dir_cos_L) at
the farthest look-ahead L): psi* is the representative of the heading modulo pi nearest
-(pi/2) clip(turn / turn_scale, -1, 1), so a route that turns left starts with its room to the left. (Counted
on the routes of seeds 0-199 from their tangents: with psi* the representative nearest 0, 31 arcs, 4 S-bends
and no random smooth lumen would need a pi turn on the way; with this rule 0, 0 and 3.) The tilt the magnet
has in the path frame is th = +-theta_m, + when its yaw axis points along t: c, except during ALIGN after a pi
turn, while the yaw is still the old one.

Phases (the 1-D modes start the magnet at their tilt through the env's reset options; MagNav-Lumen's reset
starts it flat, so the controller tilts it itself): ALIGN (tilt to 0, then yaw to psi*), TILT (tilt to
c theta_w, the working tilt: theta_2, or mode 3's start-up tilt, the 1-D ``lowest_load_pose(0, N*)``, 88 deg),
RUN (the law above). In ALIGN and TILT the along-track command F_t,cmd is realised on the usable branch of the
tilt the magnet has (the 1-D map's nearest row), without the cross-track offset, and R_x does not integrate.
An episode starts in ALIGN, or in TILT when psi* is the start yaw; measured on MagNav-Lumen-v0 and -Arc-v0
(seeds 0-59), RUN begins after 0.33 s (mode 2) / 0.47 s (mode 3), or 1.13 / 1.27-1.3 s when the start needs a
pi turn of the yaw (about half the episodes). A pi turn later goes through ALIGN and TILT again.

Gains: ``configs/controllers/lumen_mode2.yaml`` / ``lumen_mode3.yaml``: ``along`` names the 1-D preset whose
R_x, R_Fx, tilt / load gains the along-track loop uses (read from that file, not copied: the along-track
physics is the 1-D plant's), plus the cross-track and yaw gains that have no 1-D counterpart. Forces are
Profile P values times the profile's force scale, as the 1-D modes'.

``run_episodes`` (one env, episodes in turn) and ``run_batch`` (the native vector env, one episode per sub-env,
batched predict) roll them out;
``python -m magnav_gym.controllers.lumen_modes --episodes 200 --controllers mode1 mode2 mode3`` prints the
success rate and the metrics' means on every registered MagNav-Lumen id (docs/lumen_baselines.md). The
MPPI baseline is ``controllers.lumen_mppi``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import ConfigError, config_root, load_yaml, resolve_config_path
from ..params import ParameterError, UserInputError, force_scale
from ..physics import lumen_plant as LP
from ..physics.forces import force_table
from ..physics.lumen_table import lumen_force_table
from .estimator import WINDOW, SavitzkyGolay
from .gains import kind_of, load_preset, strict_gains, with_overrides
from .inverse import ForceMap, solve_window
from .modes import V_MAX, W_MAX

_NEED = ("x_cam", "y_cam", "x_m", "y_m", "psi_m", "theta_m", "x_ref", "y_ref", "heading_cos", "heading_sin")
_NEED_FORCE = _NEED + ("vx_ref", "vy_ref", "e_along", "e_cross")


def _lumen_env(env, who: str):
    """(unwrapped env, control period) of a MagNav-Lumen env or its vector env, or a UserInputError."""
    u = getattr(env, "unwrapped", env)
    cfg = getattr(u, "config", None)
    if not hasattr(u, "layout") or not hasattr(cfg, "task") or not hasattr(cfg, "action"):
        raise UserInputError(f"{who}: give a MagNav-Lumen env (gym.make('MagNav-Lumen-v0'), or its vector env "
                             "gym.make_vec('MagNav-Lumen-v0', num_envs=N, "
                             "vectorization_mode='vector_entry_point'))")
    if cfg.action.mode != "absolute":
        raise UserInputError(f"{who} speaks the absolute action mode; make the env with action.mode: absolute")
    period = getattr(u, "period", None)
    if period is None:
        period = u.core.period
    return u, float(period)


def _observation(obs, width: int, who: str) -> tuple[np.ndarray, bool]:
    o = np.asarray(obs, dtype=np.float64)
    single = o.ndim == 1
    o = np.atleast_2d(o)
    if o.ndim != 2 or o.shape[1] != width:
        raise UserInputError(f"{who}: observation has shape {np.shape(obs)}, expected ({width},) or "
                             f"(n, {width}) (the MagNav-Lumen env's observation, batch first)")
    if not np.isfinite(o).all():
        row = int(np.argwhere(~np.isfinite(o))[0, 0])
        raise UserInputError(f"{who}: observation row {row} has a non-finite entry; observations must be "
                             "finite")
    return o, single


def _wrap(a):
    """a mapped into [-pi, pi)."""
    return a - 2.0 * math.pi * np.floor((a + math.pi) / (2.0 * math.pi))


class LumenMode1:
    """Mode 1 on the path (module docstring). ``env``: a ``MagNavLumenEnv`` (or a wrapper of one, or the vector
    env): its layout, action ranges and control period."""

    name = "lumen-mode1"

    def __init__(self, env, k_p: float | None = None, k_i: float | None = None):
        u, self.period = _lumen_env(env, "LumenMode1")
        g = load_preset("mode1")
        self.k_p = g.k_p if k_p is None else float(k_p)
        self.k_i = g.k_i if k_i is None else float(k_i)
        self.scales = u.layout.scales
        self._i = {k: u.layout.index[k] for k in _NEED}
        a = u.config.action
        self.range = np.array([a.travel, a.travel, a.yaw_range, a.tilt_range])

    def initial_state(self, n: int) -> np.ndarray:
        return np.zeros((n, 2))  # the error integrals (m s)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        obs = np.atleast_2d(obs)
        n = obs.shape[0]
        st = self.initial_state(n) if state is None else np.array(state, dtype=np.float64, copy=True)
        if st.shape != (n, 2):
            raise UserInputError(f"{self.name}: state has shape {st.shape}, expected ({n}, 2); pass the state "
                                 "returned by the previous predict() or None")
        if episode_start is not None:
            st[np.asarray(episode_start, dtype=bool).reshape(-1)] = 0.0
        phys = obs * self.scales
        m = {k: phys[:, i] for k, i in self._i.items()}
        ref = np.column_stack([m["x_ref"], m["y_ref"]])
        e = ref - np.column_stack([m["x_cam"], m["y_cam"]])
        st += e * self.period
        xy = ref + self.k_p * e + self.k_i * st
        enc = np.column_stack([m["x_m"], m["y_m"]])
        xy = np.clip(xy, enc - V_MAX * self.period, enc + V_MAX * self.period)
        head = np.arctan2(m["heading_sin"], m["heading_cos"])
        psi = m["psi_m"] + np.remainder(head - m["psi_m"] + 0.5 * math.pi, math.pi) - 0.5 * math.pi
        lim = self.range[2]
        psi = np.where(psi > lim, psi - math.pi, np.where(psi < -lim, psi + math.pi, psi))
        psi = np.clip(psi, m["psi_m"] - W_MAX * self.period, m["psi_m"] + W_MAX * self.period)
        theta = np.clip(0.0, m["theta_m"] - W_MAX * self.period, m["theta_m"] + W_MAX * self.period)
        sp = np.column_stack([xy, psi, theta])
        act = np.clip(sp / self.range, -1.0, 1.0).astype(np.float32)
        return (act[0] if single else act), st


# ----------------------------------------------------------------------------------------- modes 2 and 3
def _lg(unit: str, doc: str, default=dataclasses.MISSING):
    return field(default=default, metadata={"unit": unit, "doc": doc})


@dataclass(frozen=True, kw_only=True)
class LumenGains:
    """The lumen part of LumenMode2 / LumenMode3's gains (a ``configs/controllers/lumen_mode*.yaml`` file)."""

    controller: str = _lg("-", "lumen-mode2 | lumen-mode3: the implementation the file configures")
    along: str = _lg("-", "the 1-D preset (configs/controllers/) of the along-track loop: a mode2 preset for "
                          "lumen-mode2, a mode3 preset for lumen-mode3")
    k_cross: float = _lg("N/m", "cross-track gain: F_n* = -k_cross d (Profile P; x the force scale)")
    f_cross_max: float = _lg("N", "saturation of F_n* (Profile P; x the force scale)")
    offset_max: float = _lg("m", "largest cross offset of the magnet from the MO, |v*|")
    turn_scale: float = _lg("rad", "episode start: the route's turn ahead at which psi* starts a quarter turn "
                                   "away from the turn's side")
    yaw_tol: float = _lg("rad", "ALIGN ends when the yaw is within this of psi*")
    tilt_tol: float = _lg("rad", "TILT ends when the tilt is within this of the working tilt")

    def __post_init__(self) -> None:
        if self.controller not in LUMEN_KINDS:
            raise ParameterError(f"controller = {self.controller!r}: one of {sorted(LUMEN_KINDS)}")
        for k in ("k_cross", "f_cross_max", "offset_max", "turn_scale", "yaw_tol", "tilt_tol"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ParameterError(f"{k} = {v!r}: must be a finite number >= 0 ({_doc(self, k)})")
        for k in ("f_cross_max", "turn_scale", "yaw_tol", "tilt_tol"):
            if getattr(self, k) <= 0:
                raise ParameterError(f"{k} = {getattr(self, k)!r}: must be > 0 ({_doc(self, k)})")
        if self.offset_max > 0.02:
            raise ParameterError(f"offset_max = {self.offset_max!r} m: at most 0.02 m "
                                 "(did you pass millimetres?)")


def _doc(obj, name: str) -> str:
    return next(f.metadata.get("doc", "") for f in dataclasses.fields(obj) if f.name == name)


LUMEN_KINDS = {"lumen-mode2": "mode2", "lumen-mode3": "mode3"}  # implementation -> kind of its along preset
LUMEN_PRESETS = {"lumen-mode2": "lumen_mode2.yaml", "lumen-mode3": "lumen_mode3.yaml"}


def load_lumen_gains(path) -> LumenGains:
    """A lumen gains YAML, strictly (unknown or missing keys are errors naming them)."""
    p = resolve_config_path(path)
    raw = load_yaml(p)
    try:
        return strict_gains(LumenGains, raw, p, "; a lumen gains file lists")
    except ParameterError as exc:
        raise ConfigError(f"{p}: {exc}") from None


def lumen_preset_path(name: str) -> Path:
    if name not in LUMEN_PRESETS:
        raise UserInputError(f"unknown lumen controller {name!r}: the presets are {sorted(LUMEN_PRESETS)}")
    return config_root() / "controllers" / LUMEN_PRESETS[name]


# columns of the LumenMode2 / LumenMode3 state
_BUF_X = slice(0, WINDOW)
_BUF_Y = slice(WINDOW, 2 * WINDOW)
_CNT_X, _CNT_Y, _INT, _PSI, _SIGN, _PHASE, _TH_PREV, _DX_PREV = range(2 * WINDOW, 2 * WINDOW + 8)
STATE_SIZE = 2 * WINDOW + 8
ALIGN, TILT, RUN = 0, 1, 2
_CV_PROBE = 1e-3  # m: the cross offset at which the lateral stiffness is read off the table


class _LumenForceLoop:
    """What LumenMode2 and LumenMode3 share (module docstring): estimator, path frame, yaw, phases, R_x / R_Fx
    along the path, the cross-track correction, rate limits and the action."""

    name = "lumen-force-loop"
    kind = ""  # LUMEN_KINDS key

    def __init__(self, env, gains: LumenGains | str | None = None, **overrides):
        who = type(self).__name__
        u, self.period = _lumen_env(env, who)
        if gains is None:
            gains = lumen_preset_path(self.kind)
        lg = gains if isinstance(gains, LumenGains) else load_lumen_gains(gains)
        if lg.controller != self.kind:
            raise UserInputError(f"{who}: gains of a {lg.controller} controller given to {who}, which takes "
                                 f"{self.kind} gains")
        names = {f.name for f in dataclasses.fields(LumenGains)} - {"controller", "along"}
        mine = {k: v for k, v in overrides.items() if k in names}
        if mine:
            lg = dataclasses.replace(lg, **mine)
        g1 = load_preset(lg.along)
        if kind_of(g1) != LUMEN_KINDS[self.kind]:
            raise UserInputError(f"{who}: along = {lg.along!r} is a {kind_of(g1)} preset; {self.kind} needs a "
                                 f"{LUMEN_KINDS[self.kind]} preset")
        g1 = with_overrides(g1, {k: v for k, v in overrides.items() if k not in names}, who)
        if np.ndim(getattr(g1, "n_star", 0.0)) != 0:
            raise UserInputError(f"{who}: n_star must be one number (per-env load targets are not "
                                 "supported here)")
        self.lumen_gains, self.gains = lg, g1
        cfg = u.config
        p = self.plant = cfg.plant
        self.layout = u.layout
        need = _NEED_FORCE
        missing = [k for k in need if k not in u.layout.index]
        if missing:
            raise UserInputError(f"{who}: the observation lacks {missing}")
        self.scales = u.layout.scales
        self._i = {k: u.layout.index[k] for k in need}
        dirs = [k for k in u.layout.index if k.startswith("dir_sin_")]
        self._turn = None
        if dirs:  # the farthest look-ahead's turn (the layout lists them by increasing distance)
            k = dirs[-1]
            self._turn = (u.layout.index["dir_cos_" + k[len("dir_sin_"):]], u.layout.index[k])
        a = cfg.action
        self.range = np.array([a.travel, a.travel, a.yaw_range, a.tilt_range])
        self.sg = SavitzkyGolay(self.period)
        self.fs = s = force_scale(p)
        self.weight = p.weight
        self.table = lumen_force_table(p)
        self.k_force = p.force_constant
        self.map = ForceMap(force_table(p), p.force_constant, p.weight)
        self.k_p, self.k_i, self.k_d = g1.k_p * s, g1.k_i * s, g1.k_d * s
        self.k_f, self.f_max = g1.k_f, g1.f_max * s
        self.feedforward, self.v0 = g1.feedforward, g1.v0
        self.k_cross, self.f_cross_max = lg.k_cross * s, lg.f_cross_max * s
        self.theta_work = 0.0  # set by the subclass
        self._rows = None  # the usable branch of every tilt row, built at the first ALIGN / TILT frame

    # ------------------------------------------------------------------------------ protocol
    def initial_state(self, n: int) -> np.ndarray:
        s = np.zeros((n, STATE_SIZE))
        s[:, _TH_PREV] = np.nan
        s[:, _DX_PREV] = np.nan
        return s  # _SIGN 0: not started (the first predict picks psi* and c)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        who = self.name
        obs, single = _observation(observation, len(self.scales), who)
        n = obs.shape[0]
        st = self.initial_state(n) if state is None else np.array(state, dtype=np.float64, copy=True)
        if st.shape != (n, STATE_SIZE):
            raise UserInputError(f"{who}: state has shape {st.shape}, expected ({n}, {STATE_SIZE}); pass the "
                                 "state returned by the previous predict() or None")
        if episode_start is not None:
            es = np.asarray(episode_start, dtype=bool).reshape(-1)
            if es.shape != (n,):
                raise UserInputError(f"{who}: episode_start has {es.size} entries for {n} observations")
            rows = np.flatnonzero(es)
            if len(rows):
                st[rows] = self.initial_state(len(rows))
        if not (np.isin(st[:, _SIGN], (-1.0, 0.0, 1.0)).all()
                and np.isin(st[:, _PHASE], (ALIGN, TILT, RUN)).all()
                and np.isfinite(st[:, :_TH_PREV]).all()):
            raise UserInputError(f"{who}: state is not a {type(self).__name__} state (sign, phase or buffers "
                                 "invalid); pass the state returned by the previous predict() or None")
        phys = obs * self.scales
        m = {k: phys[:, i] for k, i in self._i.items()}
        T = self.period
        x_hat, vx, _ = self.sg.update(st[:, _BUF_X], st[:, _CNT_X], m["x_cam"].copy())
        y_hat, vy, _ = self.sg.update(st[:, _BUF_Y], st[:, _CNT_Y], m["y_cam"].copy())
        hn = np.hypot(m["heading_cos"], m["heading_sin"])
        tx, ty = m["heading_cos"] / hn, m["heading_sin"] / hn
        nx, ny = -ty, tx
        dpx, dpy = x_hat - m["x_cam"], y_hat - m["y_cam"]
        e_t = m["e_along"] - (dpx * tx + dpy * ty)
        d_n = m["e_cross"] + (dpx * nx + dpy * ny)
        v_t = vx * tx + vy * ty
        vref_t = m["vx_ref"] * tx + m["vy_ref"] * ty
        head = np.arctan2(ty, tx)
        self._yaw(st, head, phys, m)
        # phases: ALIGN -> TILT -> RUN (module docstring)
        c = st[:, _SIGN]
        # the magnet's tilt in the frame where its yaw is the heading: + when its yaw axis points along t, -
        # when against (= c once ALIGN has turned it; during ALIGN after a pi turn the yaw is still the old one)
        c_act = np.where(np.cos(m["psi_m"] - head) >= 0.0, 1.0, -1.0)
        th_eff = c_act * m["theta_m"]
        yaw_err = st[:, _PSI] - m["psi_m"]
        ph = st[:, _PHASE]
        lg = self.lumen_gains
        ph[(ph == ALIGN) & (np.abs(yaw_err) <= lg.yaw_tol) & (np.abs(m["theta_m"]) <= lg.tilt_tol)] = TILT
        work = self._working_tilt(n)
        ph[(ph == TILT) & (np.abs(th_eff - work) <= lg.tilt_tol)] = RUN
        run = ph == RUN
        # E4: the force at the MO from the magnet's encoders (the plant's own 2-D table)
        f_w = self._force(x_hat, y_hat, m)
        f_t = f_w[:, 0] * tx + f_w[:, 1] * ty
        n_hat = np.maximum(self.weight - f_w[:, 2], 0.0)
        # E6-E7 along the path (R_x integrates only while running)
        st[run, _INT] = np.clip(st[run, _INT] + e_t[run] * T, -self.f_max / self.k_i, self.f_max / self.k_i)
        f_star = self.k_p * e_t + self.k_i * st[:, _INT] + self.k_d * (vref_t - v_t)
        if self.feedforward:
            pc, pf = self.plant.contact, self.plant.fluid
            k_r = pc.rolling_k0 + pc.rolling_gamma * n_hat
            f_star = f_star + (np.tanh(vref_t / self.v0) * k_r * n_hat / self.plant.mo.radius
                               + pf.wall_factor * pf.drag_coefficient * vref_t)
        f_star = np.clip(f_star, -self.f_max, self.f_max)
        f_cmd = f_star + self.k_f * (f_star - f_t)
        u_cur = (x_hat - m["x_m"]) * tx + (y_hat - m["y_m"]) * ty
        u_star, th_star = self._along(f_cmd, u_cur, th_eff, st, run)
        # ALIGN, TILT: the same force command on the usable branch of the tilt the magnet has now
        hold = ~run
        if hold.any():
            u_star[hold] = self._branch_offset(f_cmd[hold], th_eff[hold])
            th_star[hold] = th_eff[hold]
        # cross-track: a lateral force from the magnet's offset across the path
        f_n = np.clip(-self.k_cross * d_n, -self.f_cross_max, self.f_cross_max)
        g = self.table.lookup(u_star, np.full(n, _CV_PROBE), th_star).reshape(n, 3)
        c_v = np.maximum(-g[:, 1] * self.k_force / _CV_PROBE, 1e-9 * self.fs / _CV_PROBE)
        v_star = np.clip(-f_n / c_v, -self.lumen_gains.offset_max, self.lumen_gains.offset_max)
        v_star = np.where(run, v_star, 0.0)
        xm = x_hat - u_star * tx - v_star * nx
        ym = y_hat - u_star * ty - v_star * ny
        # tilt: ALIGN -> 0, TILT -> c theta_w, RUN -> c theta*; yaw held in ALIGN until the magnet is flat
        th_cmd = np.where(ph == ALIGN, 0.0, c * np.where(run, th_star, work))
        flat = np.abs(m["theta_m"]) <= self.lumen_gains.tilt_tol
        psi_cmd = np.where((ph == ALIGN) & ~flat, m["psi_m"], st[:, _PSI])
        # E8 rate limits around the encoders
        vm, wm = V_MAX * T, W_MAX * T
        sp = np.column_stack([np.clip(xm, m["x_m"] - vm, m["x_m"] + vm),
                              np.clip(ym, m["y_m"] - vm, m["y_m"] + vm),
                              np.clip(psi_cmd, m["psi_m"] - wm, m["psi_m"] + wm),
                              np.clip(th_cmd, m["theta_m"] - wm, m["theta_m"] + wm)])
        act = np.clip(sp / self.range, -1.0, 1.0).astype(np.float32)
        return (act[0] if single else act), st

    # ------------------------------------------------------------------------------ pieces
    @staticmethod
    def turned(prev: np.ndarray, state: np.ndarray) -> np.ndarray:
        """(n,) bool: psi* turned by pi (c flipped, a re-orientation) between two consecutive states."""
        return (prev[:, _SIGN] != 0.0) & (prev[:, _SIGN] != state[:, _SIGN])

    def _yaw(self, st, head, phys, m) -> None:
        """psi* (unwrapped, in the state) and its c: picked at an episode start, then followed; turned by pi
        (c flipped, phase ALIGN) when it would leave the yaw range."""
        lim = self.range[2]
        new = st[:, _SIGN] == 0.0
        if new.any():
            turn = np.zeros(len(head))
            if self._turn is not None:
                turn = np.arctan2(phys[:, self._turn[1]], phys[:, self._turn[0]])
            target = -0.5 * math.pi * np.clip(turn / self.lumen_gains.turn_scale, -1.0, 1.0)
            r1 = head - math.pi * np.floor(head / math.pi)  # [0, pi)
            r2 = r1 - math.pi
            rep = np.where(np.abs(r1 - target) <= np.abs(r2 - target), r1, r2)
            sign = np.where(np.abs(_wrap(rep - head)) < 0.5 * math.pi, 1.0, -1.0)
            st[new, _PSI] = rep[new]
            st[new, _SIGN] = sign[new]
            st[new, _PHASE] = ALIGN
        old = ~new
        if old.any():
            c = st[:, _SIGN]
            want = head + np.where(c < 0, math.pi, 0.0)
            psi = st[:, _PSI] + _wrap(want - st[:, _PSI])
            flip = old & (np.abs(psi) > lim)
            psi = np.where(flip, psi - np.sign(psi) * math.pi, psi)
            st[old, _PSI] = psi[old]
            st[flip, _SIGN] = -c[flip]
            st[flip, _PHASE] = ALIGN

    def _force(self, x_hat, y_hat, m) -> np.ndarray:
        """(n, 3) world force on the MO at (x^, y^) from the magnet at its encoders (the 2-D table)."""
        dx, dy = x_hat - m["x_m"], y_hat - m["y_m"]
        cp, sp = np.cos(m["psi_m"]), np.sin(m["psi_m"])
        g = self.table.lookup(cp * dx + sp * dy, cp * dy - sp * dx, m["theta_m"]).reshape(len(dx), 3)
        fx, fy = cp * g[:, 0] - sp * g[:, 1], sp * g[:, 0] + cp * g[:, 1]
        return np.column_stack([fx, fy, g[:, 2]]) * self.k_force

    def _branches(self) -> list:
        """The usable branch (F_x increasing, dx) of every tilt row of the 1-D map (the nearest row that has one
        where a row has none)."""
        out = []
        for th in self.map.theta:
            try:
                dx, fx, _ = self.map.usable_branch(float(th))
                out.append((fx[::-1].copy(), dx[::-1].copy()))
            except ValueError:
                out.append(None)
        have = [j for j, b in enumerate(out) if b is not None]
        return [b if b is not None else out[min(have, key=lambda k: abs(k - j))] for j, b in enumerate(out)]

    def _branch_offset(self, f_cmd, theta) -> np.ndarray:
        """dx = Phi_theta^-1(f_cmd) on the usable branch of the map's tilt row nearest each theta."""
        if self._rows is None:
            self._rows = self._branches()
        th = self.map.theta
        j = np.clip(np.rint((theta - th[0]) / (th[1] - th[0])).astype(np.int64), 0, len(th) - 1)
        out = np.empty(len(f_cmd))
        for r in np.unique(j):
            k = j == r
            fx, dx = self._rows[r]
            out[k] = np.interp(f_cmd[k], fx, dx)
        return out

    def _working_tilt(self, n: int) -> np.ndarray:
        return np.full(n, self.theta_work)

    def _along(self, f_cmd, u_cur, th_eff, st, run):
        raise NotImplementedError


class LumenMode2(_LumenForceLoop):
    """Paper mode 2 on the path: along-track force regulation at the fixed tilt theta_2, yaw along the tangent,
    cross-track correction (module docstring). Gains ``configs/controllers/lumen_mode2.yaml``."""

    name = kind = "lumen-mode2"

    def __init__(self, env, gains: LumenGains | str | None = None, **overrides):
        super().__init__(env, gains, **overrides)
        self.theta_2 = self.map.fixed_tilt_for_load(self.gains.n_target * self.fs)
        dx, fx, _ = self.map.usable_branch(self.theta_2)
        self._branch_dx, self._branch_fx = dx[::-1], fx[::-1]  # F_x increasing for np.interp
        self.theta_work = self.theta_2

    def _along(self, f_cmd, u_cur, th_eff, st, run):
        u = np.interp(f_cmd, self._branch_fx, self._branch_dx)  # clips to the branch's force range
        return u, np.full(len(u), self.theta_2)


class LumenMode3(_LumenForceLoop):
    """Paper mode 3 on the path: along-track force and tilt from the 1-D inverse problem with the floor load as
    a constraint (N <= N*, soft; N <= N_max, hard), yaw along the tangent, cross-track correction (module
    docstring). Gains ``configs/controllers/lumen_mode3.yaml``."""

    name = kind = "lumen-mode3"

    def __init__(self, env, gains: LumenGains | str | None = None, **overrides):
        super().__init__(env, gains, **overrides)
        g, s = self.gains, self.fs
        self.n_star = float(g.n_star) * s
        self.n_max = g.n_max * s
        # (F_s, N_s, dtheta_s, dx_s, w_N, w_theta, w_x), docs/model.md §5.4, as the 1-D Mode3
        self.w = np.array([1e-7 * s, 1e-7 * s, math.radians(5.0), 1e-3, g.w_n, g.w_theta, g.w_x])
        self.theta_work = self.map.lowest_load_pose(0.0, self.n_star, g.w_n, self.w[0], self.w[1])[0]
        self._out = np.zeros((0, 5))

    def _along(self, f_cmd, u_cur, th_eff, st, run):
        n = len(f_cmd)
        first = run & np.isnan(st[:, _TH_PREV])  # the first RUN frame: smooth from the pose TILT left
        st[first, _TH_PREV] = th_eff[first]
        st[first, _DX_PREV] = u_cur[first]
        th_prev = np.where(np.isnan(st[:, _TH_PREV]), th_eff, st[:, _TH_PREV])
        dx_prev = np.where(np.isnan(st[:, _DX_PREV]), u_cur, st[:, _DX_PREV])
        if self._out.shape[0] != n:
            self._out = np.zeros((n, 5))
        # the MO at 0 on the path's tangent line, the magnet at -u_cur: the 1-D problem with x^ = 0
        solve_window(self.map.fx, self.map.normal, self.map.stable, self.map.meta, np.zeros(n),
                     np.ascontiguousarray(-u_cur), np.ascontiguousarray(th_eff), np.ascontiguousarray(f_cmd),
                     np.full(n, self.n_star), self.n_max, np.ascontiguousarray(th_prev),
                     np.ascontiguousarray(dx_prev), V_MAX * self.period, W_MAX * self.period, self.w, self._out)
        u, th = self._out[:, 0].copy(), self._out[:, 1].copy()
        st[run, _TH_PREV] = th[run]
        st[run, _DX_PREV] = u[run]
        return u, th


CONTROLLERS = {"mode1": LumenMode1, "mode2": LumenMode2, "mode3": LumenMode3}


# ------------------------------------------------------------------------------------------ roll-outs
def run_episodes(env, policy, episodes: int, seed: int = 0, late: float = 2.0) -> list[dict]:
    """``episodes`` episodes of ``policy`` on ``env`` with seeds seed, seed + 1, ...: their ``info["metrics"]``
    plus ``lost``, ``steps``, ``NMax_late`` (the floor load's maximum over the frames ending after ``late``
    seconds: past the start state, where the magnet starts flat under the MO at 2.26 uN, and past modes 2 and
    3's start-up, ALIGN and TILT, which end by 1.3 s at the latest) and ``turns`` (modes 2 and 3's pi turns of
    the yaw, re-orientations; 0 for a policy without ``turned``)."""
    out = []
    period = _lumen_env(env, "run_episodes")[1]
    turned = getattr(policy, "turned", None)
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        state, start, steps, n_late, turns = None, np.ones(1, dtype=bool), 0, 0.0, 0
        while True:
            prev = state
            act, state = policy.predict(obs, state, start, True)
            if turned is not None and prev is not None:
                turns += int(turned(prev, state)[0])
            start[:] = False
            obs, _, te, tr, info = env.step(act)
            steps += 1
            if steps * period > late:
                n_late = max(n_late, float(info["step_log"][LP.D_N_MAX]))
            if te or tr:
                out.append({**{key: float(v) for key, v in info["metrics"].items()}, "lost": bool(info["lost"]),
                            "steps": steps, "NMax_late": n_late, "turns": turns})
                break
    return out


def run_batch(env_id: str, controller: str, seeds, late: float = 2.0, **make_kwargs) -> list[dict]:
    """One episode per seed of ``CONTROLLERS[controller]`` on the native vector env of ``env_id`` (one sub-env
    per seed, one batched predict per step): the rows of ``run_episodes``, equal to it seed by seed (the vector
    env equals N single envs reset with those seeds)."""
    import gymnasium as gym

    seeds = [int(s) for s in seeds]
    n = len(seeds)
    if n < 1:
        raise UserInputError("run_batch: give at least one seed")
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **make_kwargs)
    pol = CONTROLLERS[controller](venv)
    obs, _ = venv.reset(seed=seeds)
    period = venv.core.period
    state, start = None, np.ones(n, dtype=bool)
    live = np.ones(n, dtype=bool)
    steps = np.zeros(n, dtype=np.int64)
    n_late = np.zeros(n)
    turns = np.zeros(n, dtype=np.int64)
    turned = getattr(pol, "turned", None)
    rows: list = [None] * n
    while live.any():
        prev = state
        act, state = pol.predict(obs, state, start, True)
        if turned is not None and prev is not None:
            turns += turned(prev, state) & live
        start[:] = False
        obs, _, te, tr, info = venv.step(act)
        steps[live] += 1
        late_now = (steps * period > late) & live
        n_late[late_now] = np.maximum(n_late[late_now], info["step_log"][late_now, LP.D_N_MAX])
        done = (te | tr) & live
        for i in np.flatnonzero(done):
            rows[i] = {**{k: float(v[i]) for k, v in info["metrics"].items()}, "lost": bool(info["lost"][i]),
                       "steps": int(steps[i]), "NMax_late": float(n_late[i]), "turns": int(turns[i])}
        live &= ~done
    venv.close()
    return rows


COLUMNS = (("success", "success", "{:.1%}"), ("lost", "lost", "{:d}"), ("turns", "pi turns", "{:d}"),
           ("Er", "Er mm", "{:.3f}"),
           ("ErMax", "ErMax mm", "{:.3f}"), ("cross_rms", "cross mm", "{:.3f}"), ("NMax", "NMax uN", "{:.3f}"),
           ("NMax_late", "NMax>2s uN", "{:.3f}"), ("N_side_max", "Nside uN", "{:.3f}"),
           ("side_time", "side s", "{:.2f}"), ("progress", "progress", "{:.3f}"))
_UNIT = {"Er": 1e3, "ErMax": 1e3, "cross_rms": 1e3, "NMax": 1e6, "NMax_late": 1e6, "N_side_max": 1e6}


def summarise(rows: list[dict]) -> dict:
    """Success rate, the number of episodes lost and of those with a pi turn of the yaw, and the means of the
    metrics (display units: mm, uN, s) of ``rows``."""
    out = {"n": len(rows), "success": float(np.mean([r["success"] for r in rows])),
           "lost": int(sum(r["lost"] for r in rows)), "turns": int(sum(r["turns"] > 0 for r in rows))}
    for k, *_ in COLUMNS[3:]:
        out[k] = float(np.mean([r[k] for r in rows])) * _UNIT.get(k, 1.0)
    return out


def _row(cells) -> str:
    return " ".join(f"{c:>10s}" if j > 1 else f"{c:26s}" if j == 0 else f"{c:12s}" for j, c in enumerate(cells))


def main(argv=None) -> int:
    import argparse
    import os

    import gymnasium as gym

    import magnav_gym  # noqa: F401 - registers the ids
    from ..registration import LUMEN_TASKS

    ap = argparse.ArgumentParser(description="The path baselines (modes 1-3) on the registered MagNav-Lumen "
                                             "tasks")
    ap.add_argument("--episodes", type=int, default=20, help="trials per task: seeds seed, ..., "
                    "seed + episodes - 1")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--ids", nargs="*", default=list(LUMEN_TASKS))
    ap.add_argument("--controllers", nargs="*", default=["mode1"], choices=sorted(CONTROLLERS))
    ap.add_argument("--single", action="store_true", help="run the episodes one by one on gym.make(id) instead "
                    "of one batch on the native vector env (the same numbers, slower)")
    ap.add_argument("--markdown", action="store_true", help="print a Markdown table")
    ap.add_argument("--json", default=None, help="also write every trial's row to this JSON file")
    a = ap.parse_args(argv)
    if a.episodes < 1:
        raise SystemExit("--episodes must be >= 1")
    bad = [i for i in a.ids if i not in LUMEN_TASKS]
    if bad:
        raise SystemExit(f"--ids: {bad} are not MagNav-Lumen ids; the ids are {list(LUMEN_TASKS)}")
    heads = ["id", "controller"] + [h for _, h, _ in COLUMNS] + ["wall s"]
    if a.markdown:
        print("| " + " | ".join(heads) + " |")
        print("|" + "|".join("---" for _ in heads) + "|")
    else:
        print(_row(heads))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    trials: dict = {}
    for env_id in a.ids:
        for ctl in a.controllers:
            t0 = time.perf_counter()
            seeds = range(a.seed, a.seed + a.episodes)
            if a.single:
                env = gym.make(env_id)
                rows = run_episodes(env, CONTROLLERS[ctl](env), a.episodes, a.seed)
            else:
                rows = run_batch(env_id, ctl, seeds)
            s = summarise(rows)
            wall = time.perf_counter() - t0
            trials[f"{env_id} {ctl}"] = [{"seed": k, **r} for k, r in zip(seeds, rows)]
            cells = [env_id, ctl] + [f"{s['success']:.1%} ({round(s['success'] * s['n'])}/{s['n']})"] + \
                [fmt.format(s[k]) for k, _, fmt in COLUMNS[1:]] + [f"{wall:.0f}"]
            if a.markdown:
                print("| " + " | ".join(cells) + " |", flush=True)
            else:
                print(_row(cells), flush=True)
    load2 = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    if a.json:
        import json

        with open(a.json, "w", encoding="utf-8") as fh:
            json.dump(trials, fh)
    print(f"(load average {load:.2f} at the start, {load2:.2f} at the end; {os.cpu_count()} cores)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
