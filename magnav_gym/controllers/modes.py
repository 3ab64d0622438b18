"""The paper's three controllers as policies with Stable-Baselines3's ``predict`` protocol (docs/model.md §5).

* ``Mode1`` -- position only: x_m_ref = x* + K_1 e + K_1i sum e T, theta_ref = 0 (§5.2).
* ``Mode2`` -- horizontal-force regulation at the fixed tilt theta_2 that caps N on the usable branch at
  1.9 uN (§5.3, "fixed-angle scaling").
* ``Mode3`` -- force plus tilt optimisation with the normal load as a constraint (§5.4, ``inverse.py``).

They see only the observation (camera pose, encoders, reference), like a learned agent; their internal
model is the plant's own force table and nominal parameters. Controller memory (the Savitzky-Golay buffer,
the integrator, the previous inverse solution) travels in ``state`` and is reset where ``episode_start``
is true, so ``stable_baselines3.common.evaluation.evaluate_policy`` and our evaluator take them as they
take a trained model. All arrays are batched: one call serves N envs.

Gains come from YAML (``gains.py``, ``configs/controllers/``): each scripted name of ``POLICIES`` is one
implementation with one gains file, e.g. ``mode3`` (the project's improved baseline, with E6's friction/drag
feed-forward) and ``mode3-paper`` (R_x on the measured error alone, the paper's structure, §5.8). Force-loop
gains are Profile P values times the profile's force scale.
"""

from __future__ import annotations

import math

import numpy as np

from ..config import EnvConfig, make_config
from ..envs.spaces import ObservationLayout, action_for_setpoints, apply_actions
from ..params import UserInputError, force_scale
from ..physics.forces import force_table
from .estimator import WINDOW, SavitzkyGolay, magnetic_force_estimate
from .gains import GAIN_TYPES, PRESETS, kind_of, load_gains, load_preset, with_overrides
from .inverse import ForceMap, solve_window

# columns of the controller state
_BUF = slice(0, WINDOW)
_COUNT = WINDOW
_INT = WINDOW + 1
_TH_PREV = WINDOW + 2
_DX_PREV = WINDOW + 3
_SP_X = WINDOW + 4
_SP_TH = WINDOW + 5
STATE_SIZE = WINDOW + 6

V_MAX = 0.12  # m/s, drive rate limit used by the controllers (E8)
W_MAX = 8.0  # rad/s


class ScriptedPolicy:
    """Common loop: measurement -> smoothed differentiation -> setpoints -> rate limits -> action."""

    name = "scripted"
    kind = "scripted"  # the GAIN_TYPES key of the implementation

    def __init__(self, config: EnvConfig | dict | str | None = None, gains=None, *, name: str | None = None,
                 **overrides):
        """``gains``: a ``gains.Mode*Gains`` (None: the file of preset ``name``, default the class's own);
        ``overrides``: single gains replaced (arrays allowed, e.g. one N* per env)."""
        self.name = name or type(self).name
        g = load_preset(name if name in PRESETS else self.kind) if gains is None else gains
        if not isinstance(g, GAIN_TYPES[self.kind]):
            what = f"gains of a {kind_of(g)} controller" if type(g) in GAIN_TYPES.values() else repr(g)
            raise UserInputError(f"{self.name}: {what} given to {type(self).__name__}, which takes a "
                                 f"{GAIN_TYPES[self.kind].__name__} (override single gains by keyword)")
        self.gains = with_overrides(g, overrides, self.name)
        self.config = make_config(config)
        p = self.config.plant
        self.plant = p
        self.layout = ObservationLayout(self.config.observation)
        self.period = p.control_period
        self.sg = SavitzkyGolay(self.period)
        self.table = force_table(p)
        self.force_constant = p.force_constant
        self.weight = p.weight
        self.fs = force_scale(p)
        self.initial_theta = 0.0
        ix = self.layout.index
        need = ("x_cam", "x_m", "theta_m", "x_ref", "x_ref_dot")
        self.layout.require(need, f"scripted policy {self.name}")
        self._i = {k: ix[k] for k in need}

    # ------------------------------------------------------------------------------ protocol
    def initial_state(self, n: int) -> np.ndarray:
        s = np.zeros((n, STATE_SIZE))
        s[:, _TH_PREV] = self.initial_theta
        s[:, _DX_PREV] = np.nan
        s[:, _SP_TH] = self.initial_theta
        return s

    def reset_options(self) -> dict:
        """Options for ``env.reset`` that start the magnet where this controller wants it (a float, or one
        tilt per env when the controller's gains are given per env: a list of that length)."""
        th = np.asarray(self.initial_theta, dtype=float)
        return {"theta0": float(th) if th.ndim == 0 else th.tolist()}

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        obs = np.atleast_2d(obs)
        n = obs.shape[0]
        st = self.initial_state(n) if state is None else np.array(state, dtype=np.float64, copy=True)
        if st.shape != (n, STATE_SIZE):
            raise UserInputError(f"{self.name}: state has shape {st.shape}, expected ({n}, {STATE_SIZE}); "
                             "pass the state returned by the previous predict() or None")
        if episode_start is not None:
            rows = np.flatnonzero(np.asarray(episode_start, dtype=bool).reshape(-1))
            if len(rows):
                st[rows] = self.initial_state(len(rows))
        phys = obs * self.layout.scales
        m = {k: phys[:, i] for k, i in self._i.items()}
        x_hat, v_hat, _ = self.sg.update(st[:, _BUF], st[:, _COUNT], m["x_cam"].copy())
        sp = self._setpoints(m, x_hat, v_hat, st)
        # E8: rate limits around the current magnet pose (encoders)
        sp[:, 0] = np.clip(sp[:, 0], m["x_m"] - V_MAX * self.period, m["x_m"] + V_MAX * self.period)
        sp[:, 1] = np.clip(sp[:, 1], m["theta_m"] - W_MAX * self.period, m["theta_m"] + W_MAX * self.period)
        prev = st[:, [_SP_X, _SP_TH]]
        act = action_for_setpoints(sp, prev, self.config.action).astype(np.float32)
        # remember the setpoints the env will really apply (in incremental mode a clipped action moves
        # them less than asked), with the env's own mapping
        apply_actions(act, prev, self.config.action)
        st[:, _SP_X] = prev[:, 0]
        st[:, _SP_TH] = prev[:, 1]
        return (act[0] if single else act), st

    def _setpoints(self, m, x_hat, v_hat, st) -> np.ndarray:
        raise NotImplementedError


class Mode1(ScriptedPolicy):
    """Position only (paper mode 1): the magnet leads the reference by a PI correction of the error."""

    name = kind = "mode1"

    def __init__(self, config=None, gains=None, *, name=None, **overrides):
        super().__init__(config, gains, name=name, **overrides)
        self.k_p, self.k_i = self.gains.k_p, self.gains.k_i

    def _setpoints(self, m, x_hat, v_hat, st):
        e = m["x_ref"] - x_hat
        st[:, _INT] += e * self.period
        return np.column_stack([m["x_ref"] + self.k_p * e + self.k_i * st[:, _INT], np.zeros(len(e))])


class _ForceLoop(ScriptedPolicy):
    """Outer position loop R_x (E6) and inner force loop R_Fx (E7) shared by modes 2 and 3. With
    ``feedforward: false`` (the paper presets) F_x* is the PID of the measured error alone."""

    def __init__(self, config=None, gains=None, *, name=None, **overrides):
        super().__init__(config, gains, name=name, **overrides)
        g, s = self.gains, self.fs
        self.k_p, self.k_i, self.k_d = g.k_p * s, g.k_i * s, g.k_d * s
        self.k_f = g.k_f
        self.f_max = g.f_max * s
        self.feedforward, self.v0 = g.feedforward, g.v0
        self.map = ForceMap(self.table, self.force_constant, self.weight)

    def _force_command(self, m, x_hat, v_hat, st):
        f_hat = magnetic_force_estimate(self.table, self.force_constant, x_hat - m["x_m"], m["theta_m"])
        e = m["x_ref"] - x_hat
        st[:, _INT] = np.clip(st[:, _INT] + e * self.period, -self.f_max / self.k_i, self.f_max / self.k_i)
        f_star = self.k_p * e + self.k_i * st[:, _INT] + self.k_d * (m["x_ref_dot"] - v_hat)
        if self.feedforward:
            p = self.plant
            n_hat = np.maximum(self.weight - f_hat[:, 1], 0.0)  # E5: vertical balance on the wall
            k_r = p.contact.rolling_k0 + p.contact.rolling_gamma * n_hat
            f_star = f_star + (np.tanh(m["x_ref_dot"] / self.v0) * k_r * n_hat / p.mo.radius
                               + p.fluid.wall_factor * p.fluid.drag_coefficient * m["x_ref_dot"])
        f_star = np.clip(f_star, -self.f_max, self.f_max)
        return f_star + self.k_f * (f_star - f_hat[:, 0])


class Mode2(_ForceLoop):
    """Horizontal-force regulation at a fixed tilt (paper mode 2, "fixed-angle scaling")."""

    name = kind = "mode2"

    def __init__(self, config=None, gains=None, *, name=None, **overrides):
        super().__init__(config, gains, name=name, **overrides)
        self.theta_2 = self.map.fixed_tilt_for_load(self.gains.n_target * self.fs)
        dx, fx, _ = self.map.usable_branch(self.theta_2)
        self._branch_dx, self._branch_fx = dx[::-1], fx[::-1]  # F_x increasing for np.interp
        self.initial_theta = self.theta_2

    def _setpoints(self, m, x_hat, v_hat, st):
        f_cmd = self._force_command(m, x_hat, v_hat, st)
        dx = np.interp(f_cmd, self._branch_fx, self._branch_dx)  # clips to the branch's force range
        return np.column_stack([x_hat - dx, np.full(len(dx), self.theta_2)])


class Mode3(_ForceLoop):
    """Force plus tilt optimisation with the normal load as a constraint (paper mode 3)."""

    name = kind = "mode3"

    def __init__(self, config=None, gains=None, *, name=None, **overrides):
        super().__init__(config, gains, name=name, **overrides)
        g, s = self.gains, self.fs
        w_n, w_theta, w_x = g.w_n, g.w_theta, g.w_x
        self.n_star = np.asarray(g.n_star, dtype=float) * s
        self.n_max = g.n_max * s
        # (F_s, N_s, dtheta_s, dx_s, w_N, w_theta, w_x), docs/model.md §5.4
        self.w = np.array([1e-7 * s, 1e-7 * s, math.radians(5.0), 1e-3, w_n, w_theta, w_x])
        # the start-up pose is N*'s own: with N* given per env (a sweep, a calibration batch) each env starts at
        # the lowest-load pose of its N* (one shared start, the smallest N*'s, made the envs of a batch depend on
        # each other)
        stars = np.atleast_1d(self.n_star)
        poses = {v: self.map.lowest_load_pose(0.0, float(v), w_n, self.w[0], self.w[1])[0] for v in set(stars.tolist())}
        th0 = np.array([poses[v] for v in stars.tolist()])
        self.initial_theta = float(th0[0]) if np.ndim(self.n_star) == 0 else th0
        self._out = np.zeros((0, 5))

    def _setpoints(self, m, x_hat, v_hat, st):
        n = len(x_hat)
        f_cmd = np.broadcast_to(self._force_command(m, x_hat, v_hat, st), (n,)).copy()
        dx_prev = st[:, _DX_PREV]
        dx_prev = np.where(np.isnan(dx_prev), x_hat - m["x_m"], dx_prev)
        if self._out.shape[0] != n:
            self._out = np.zeros((n, 5))
        solve_window(self.map.fx, self.map.normal, self.map.stable, self.map.meta,
                     np.ascontiguousarray(x_hat), np.ascontiguousarray(m["x_m"]),
                     np.ascontiguousarray(m["theta_m"]), f_cmd, np.broadcast_to(self.n_star, (n,)).copy(),
                     self.n_max, st[:, _TH_PREV].copy(), np.ascontiguousarray(dx_prev),
                     V_MAX * self.period, W_MAX * self.period, self.w, self._out)
        dx, th = self._out[:, 0], self._out[:, 1]
        st[:, _TH_PREV] = th
        st[:, _DX_PREV] = dx
        return np.column_stack([x_hat - dx, th])


IMPLEMENTATIONS = {"mode1": Mode1, "mode2": Mode2, "mode3": Mode3}
# the registry of scripted controller names (name -> gains file in configs/controllers/); every place that
# takes a scripted name resolves it here
POLICIES = PRESETS


def make_policy(name: str, config=None, **kwargs) -> ScriptedPolicy:
    """The scripted controller ``name`` of ``POLICIES`` with its gains file; ``kwargs`` override single gains."""
    if name not in POLICIES:
        raise UserInputError(f"unknown policy {name!r}: scripted policies are {sorted(POLICIES)}, or pass the "
                         "path of a Stable-Baselines3 .zip")
    gains = load_preset(name)
    return IMPLEMENTATIONS[kind_of(gains)](config, gains, name=name, **kwargs)


def policy_from_file(path, config=None, **kwargs) -> ScriptedPolicy:
    """A scripted controller from any gains YAML (``controller:`` names the implementation)."""
    gains = load_gains(path)
    return IMPLEMENTATIONS[kind_of(gains)](config, gains, name=str(path), **kwargs)


class RandomPolicy:
    """Uniform random actions in [-1, 1]^2 (the 0 of the normalised scores); seeded, so reproducible."""

    name = "random"

    def __init__(self, config=None, seed: int = 0):
        self.config = make_config(config)
        self.rng = np.random.default_rng(seed)

    def reset_options(self) -> dict:
        return {"theta0": self.config.termination.initial_theta}

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation)
        shape = (2,) if obs.ndim == 1 else (obs.shape[0], 2)
        return self.rng.uniform(-1.0, 1.0, shape).astype(np.float32), state
