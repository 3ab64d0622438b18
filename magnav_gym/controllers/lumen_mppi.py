"""A model-predictive baseline of MagNav-Lumen (issue 23 item 7): MPPI on the env's own compiled 2-D plant.

``LumenMPPI`` is model-predictive path integral control (G. Williams, P. Drews, B. Goldfain, J. M. Rehg and
E. A. Theodorou, "Information-theoretic MPC for model-based reinforcement learning", ICRA 2017; the
information-theoretic form of MPPI). Every control step it

1. copies the env's current plant state (an **oracle**: the true state, read from ``env.unwrapped.core``, see
   below) into K rows,
2. samples K action sequences over H frames, u_k = u_nom + eps_k, eps_k Gaussian of std sigma per frame and axis
   (action units), correlated in time as AR(1) (eps_j = b eps_{j-1} + sqrt(1 - b^2) w_j, b = ``smoothing``:
   a sequence explores a sustained offset, not frame-to-frame jitter the drives filter out anyway), clipped to
   [-1, 1] as the env clips; sample 0 is the nominal itself; a share ``prior_fraction`` (1/8) of the samples is
   drawn around a second mean, mode 1's P term over the horizon (``prior``; sample 1 is it unperturbed), a
   mixture proposal that keeps mode 1's way out of a wall or a bend within reach of the weights,
3. rolls the K sequences out as ONE batch through ``physics.lumen_plant`` (the env's packed parameters, force
   table, route channel, substeps; H calls of the plant kernel over K rows),
4. scores each with the env's own reward terms (``MagNavLumenEnv`` docstring, the env's weights): the tracking
   integral, the floor and side-wall load integrals, the action rate, the safety cost's weight, and the lost
   penalty (w_l x the frames left, once; a rollout stops costing once lost, as an episode ends there),
   S_k = -sum of the rewards over the horizon. The goal's termination is not modelled: the env's reward is
   negative every frame (the floor load alone costs ~2 per frame), so a planner that stops costing at the goal
   races the MO there ahead of the reference (measured with it: MagNav-Lumen-SBend-v0 seed 105, Er 22.8 mm,
   ErMax 43 mm, yet a success); without it the MO reaches the goal with the reference. One planner-only term:
   a frame that ends with the MO farther than ``reach`` (5 mm) from the magnet in x-y costs
   w_l ((d - reach) / e_s)^2 more (w_l the env's lost weight, e_s its 1 mm error scale); the env loses the MO
   only at 20 mm. Without it the planner trades tracking for load the way the reward invites (pulling the
   magnet off the MO lowers the floor load N far more than the 1-2 mm of error costs, the side wall taking the
   lateral load: measured on MagNav-Lumen-SBend-v0 seeds 0 and 1, the offset grew to 14-16 mm) and a 10-frame
   horizon sees the loss too late,
5. weights them w_k = exp(-(S_k - min S) / lambda) / sum, sets u_nom <- sum_k w_k u_k and applies its first
   action; the nominal is then shifted by one frame (warm start), its new last frame the old last one moved by
   the reference point's displacement over that frame (x, y; yaw and tilt held).

State source: the oracle. The plant state has hidden parts the rig does not measure (MO velocity and regime,
drive rates and currents, the setpoint filters) and the camera is noisy and late, so a state reconstructed from
the observation would make the planner's model wrong in ways that are not MPPI's; reading the true state makes
this baseline what MPC with a perfect model achieves on the task: an honest upper baseline for learned
controllers that see only the observation, not a deployable rig controller. With ``substep_factor = 1`` its
model is the env's (the predicted cost of an action sequence equals minus the env's reward sum, tested); the
default factor 4 adds the small integration error measured in docs/lumen_mppi.md.

The rollouts run on the serial kernel (``lumen_plant._lumen_serial``; ``threaded=True`` picks the threaded one):
on the shared 2-core VM the threaded kernel was 1.6x faster when the machine was quiet but 6x slower when it
was loaded (its threads wait on each other through every scheduler slice; ``benchmarks/bench_lumen_mppi.py``,
docs/lumen_mppi.md). The defaults (K = 128, H = 10) took 6.96 ms per control step there, 0.21 of the 30 Hz
budget, on a quiet machine.

Predict protocol (SB3's, as ``lumen_modes.LumenMode1``): ``predict(obs, state, episode_start, deterministic)``
returns (action, state); ``state`` is the nominal sequence (1, H, 4) in action units (None or an episode start
rebuilds it: the magnet under the reference's next H points, yaw and tilt at the drives' current setpoints).
One env only (the oracle reads row 0 of the env's core). Seeded: a fresh controller with the same ``seed`` on
the same env episodes repeats its actions exactly; ``deterministic`` is accepted for the protocol (the planner
is always seeded).
"""

from __future__ import annotations

import math

import numpy as np

from ..params import UserInputError
from ..physics import lumen_plant as LP
from ..physics.lumen_geometry import reference_point

DEFAULTS = {"samples": 128, "horizon": 10, "temperature": 1.0, "sigma": (0.02, 0.02, 0.05, 0.05),
            "substep_factor": 4, "reach": 0.005, "smoothing": 0.8, "prior_fraction": 0.125}


def _env_of(env):
    u = getattr(env, "unwrapped", env)
    core = getattr(u, "core", None)
    if core is None or not hasattr(core, "packed") or not hasattr(u, "config") or not hasattr(u.config, "task"):
        raise UserInputError("LumenMPPI: give a MagNav-Lumen env (gym.make('MagNav-Lumen-v0')); it reads the env's "
                             "plant state and parameters")
    if core.n != 1:
        raise UserInputError(f"LumenMPPI plans for one env; the given core holds {core.n}: use a single "
                             "MagNavLumenEnv (gym.make), not a vector env")
    if u.config.action.mode != "absolute":
        raise UserInputError("LumenMPPI speaks the absolute action mode; make the env with action.mode: absolute")
    return u, core



def _number(x) -> float:
    """``float(x)``, or NaN where x is not a number (the range checks then refuse it with their message)."""
    try:
        return float(x)
    except (TypeError, ValueError):
        return float("nan")

class LumenMPPI:
    """MPPI on the env's plant (module docstring).

    Args:
        env: a MagNav-Lumen env (``gym.make`` of a registered id, or ``MagNavLumenEnv``); the oracle state and
            every model parameter are read from it, so the controller follows that env's episodes.
        samples: K, the sampled sequences per control step (>= 2).
        horizon: H, frames planned (>= 1).
        temperature: lambda (> 0), in reward units (the env's reward per frame is O(1)).
        sigma: the sampling noise per frame, action units, one value or four (a_x, a_y, a_psi, a_theta); the
            default 0.02 on x, y is 1.2 mm of setpoint at the 60 mm travel.
        substep_factor: the planner's model takes round(substeps / f) substeps of period / that per frame (the
            env: 167 of 0.2 ms). 1 is the env's own integration (the predicted cost of an action sequence then
            equals the env's reward sum); the default 4 (42 substeps of 0.79 ms) is 4x cheaper and, measured along
            mode-1 episodes (``benchmarks/bench_lumen_mppi.py --accuracy``), moves the MO by a median 2-4 um
            (max ~40 um) per frame from the env's and the floor-load integral by a median 0.02 %.
        reach: the MO-magnet distance (m, x-y) beyond which the planner adds its reach penalty, in (0, the env's
            lost_distance] (module docstring).
        smoothing: b in [0, 1), the noise's correlation from one frame to the next (0: white noise).
        prior_fraction: the share of the K samples drawn around ``prior`` (mode 1's P term over the horizon)
            instead of the nominal, in [0, 0.5] (0: plain MPPI around the nominal).
        seed: of the sampling stream.
        threaded: roll out on the threaded kernel (numba prange) instead of the serial one.
    """

    name = "lumen-mppi"

    def __init__(self, env, samples: int = DEFAULTS["samples"], horizon: int = DEFAULTS["horizon"],
                 temperature: float = DEFAULTS["temperature"], sigma=DEFAULTS["sigma"],
                 substep_factor: int = DEFAULTS["substep_factor"], reach: float = DEFAULTS["reach"],
                 smoothing: float = DEFAULTS["smoothing"], prior_fraction: float = DEFAULTS["prior_fraction"],
                 seed: int = 0,
                 threaded: bool = False):
        self.env, self.core = _env_of(env)
        for name, v, lo in (("samples", samples, 2), ("horizon", horizon, 1), ("substep_factor", substep_factor, 1)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise UserInputError(f"LumenMPPI: {name} = {v!r}: give an integer >= {lo} (default "
                                     f"{DEFAULTS[name]})")
        if samples > 65536 or horizon > 600:
            raise UserInputError(f"LumenMPPI: samples = {samples}, horizon = {horizon}: at most 65536 samples and "
                                 "600 frames (the budget is one control period; see benchmarks/bench_lumen_mppi.py)")
        lam = _number(temperature)
        if not (math.isfinite(lam) and lam > 0):
            raise UserInputError(f"LumenMPPI: temperature (lambda) = {temperature!r}: give a finite number > 0 "
                                 f"(default {DEFAULTS['temperature']})")
        try:
            sig = np.broadcast_to(np.asarray(sigma, dtype=np.float64), (4,)).copy()
        except (TypeError, ValueError):
            raise UserInputError(f"LumenMPPI: sigma = {sigma!r}: give one number or four (a_x, a_y, a_psi, "
                                 f"a_theta) in action units, each in (0, 1], e.g. {DEFAULTS['sigma']}") from None
        if not (np.all(np.isfinite(sig)) and np.all(sig > 0) and np.all(sig <= 1)):
            raise UserInputError(f"LumenMPPI: sigma = {sigma!r}: each value must be in (0, 1] (action units; "
                                 f"default {DEFAULTS['sigma']})")
        self.K, self.H, self.lam, self.sigma = int(samples), int(horizon), lam, sig
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.threaded = bool(threaded)
        c = self.core
        cfg = c.config
        self.rw = cfg.reward
        self.range = c.range.copy()
        self.period = c.period
        rch = _number(reach)
        if not (math.isfinite(rch) and 0 < rch <= cfg.termination.lost_distance):
            raise UserInputError(f"LumenMPPI: reach = {reach!r} m: give a distance in (0, "
                                 f"{cfg.termination.lost_distance}] m, the env's termination.lost_distance "
                                 f"(default {DEFAULTS['reach']} m; did you pass millimetres?)")
        self.reach = rch
        sm = _number(smoothing)
        if not (math.isfinite(sm) and 0.0 <= sm < 1.0):
            raise UserInputError(f"LumenMPPI: smoothing = {smoothing!r}: give a correlation in [0, 1) (default "
                                 f"{DEFAULTS['smoothing']}; 0 is white noise)")
        self.smoothing = sm
        pf = _number(prior_fraction)
        if not (math.isfinite(pf) and 0.0 <= pf <= 0.5):
            raise UserInputError(f"LumenMPPI: prior_fraction = {prior_fraction!r}: give a share in [0, 0.5] "
                                 f"(default {DEFAULTS['prior_fraction']}; 0 samples around the nominal only)")
        self.prior_fraction = pf
        self.lost_distance = cfg.termination.lost_distance
        if substep_factor > c.substeps:
            raise UserInputError(f"LumenMPPI: substep_factor = {substep_factor} exceeds the env's {c.substeps} "
                                 f"substeps per frame: give 1 .. {c.substeps} (default {DEFAULTS['substep_factor']})")
        self.substep_factor = int(substep_factor)
        self.model_substeps = max(1, int(round(c.substeps / self.substep_factor)))
        self.model_substep = c.substep if self.substep_factor == 1 else self.period / self.model_substeps
        K = self.K
        # the rollout batch: K rows of the env's packed parameters (one parameter set is shared by the env)
        self.packed = np.ascontiguousarray(np.repeat(c.packed[:1], K, axis=0))
        self.lpacked = np.ascontiguousarray(np.repeat(c.lpacked[:1], K, axis=0))
        self.state = np.zeros((K, len(LP.STATE_FIELDS)))
        self.start = np.zeros((1, len(LP.STATE_FIELDS)))
        self.cmd = np.zeros((K, 4))
        self.ref = np.zeros((K, len(LP.REFERENCE_FIELDS)))
        self.diag = np.zeros((K, len(LP.DIAG_FIELDS)))
        self.last_costs = np.zeros(K)
        self.last_weights = np.full(K, 1.0 / K)

    # ------------------------------------------------------------------------------------------ model
    def _lumen(self) -> LP.LumenBatch:
        """The env's route channel as a one-lumen batch (the kernel shares a single lumen over all rows)."""
        b = self.core.plant_lumen  # row 0, C-contiguous views (the kernel's compiled array layout)
        return LP.LumenBatch(b.points[:1], b.tangents[:1], b.n_points[:1], b.ds[:1], b.half_width[:1])

    def _references(self, frame: int, lumen: LP.LumenBatch) -> np.ndarray:
        """(H + 1, 4): the env's reference point (x*, y*, vx*, vy*) at frames frame .. frame + H."""
        c = self.core
        row = c.row_arr[0]
        m = int(lumen.n_points[0])
        pts, tans, ds = lumen.points[0, :m], lumen.tangents[0, :m], float(lumen.ds[0])
        out = np.empty((self.H + 1, 4))
        for j in range(self.H + 1):
            out[j] = reference_point(row, (frame + j) * self.period, pts, tans, ds)[:4]
        return out

    def rollout_costs(self, actions: np.ndarray) -> np.ndarray:
        """S_k = -(the env's reward summed over the horizon) of each of the K' <= K action sequences ``actions``
        (K', H, 4) in action units, started from the env's current plant state (the oracle)."""
        a = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)
        if a.ndim != 3 or a.shape[1:] != (self.H, 4) or not 1 <= a.shape[0] <= self.K:
            raise UserInputError(f"rollout_costs: actions must have shape (K', {self.H}, 4) with 1 <= K' <= "
                                 f"{self.K}, got {np.shape(actions)}")
        if not np.all(np.isfinite(a)):
            raise UserInputError("rollout_costs: actions must be finite")
        c, rw = self.core, self.rw
        n = a.shape[0]
        lumen = self._lumen()
        frame = int(c.frame[0])
        refs = self._references(frame, lumen)
        st, cmd, ref, diag = self.state[:n], self.cmd[:n], self.ref[:n], self.diag[:n]
        self.start[0] = c.state[0]
        st[:] = self.start
        pk, lpk = self.packed[:n], self.lpacked[:n]
        kernel = LP._lumen_parallel if self.threaded else LP._lumen_serial
        T, n_s2, es2 = self.period, c.n_s * c.n_s, rw.error_scale ** 2
        L = float(c.route_length[0])
        prev = np.repeat(c.prev_action[:1], n, axis=0)
        alive = np.ones(n, dtype=bool)
        cost = np.zeros(n)
        for j in range(self.H):
            fr = frame + j + 1
            if fr > c.max_frames:
                break  # the episode is truncated there: nothing beyond it is scored
            cmd[:] = a[:, j] * self.range
            ref[:, :4] = refs[j]
            ref[:, 4:] = refs[j + 1]
            kernel(st, cmd, pk, lpk, ref, c.tables[0], c.tables[1], lumen.points, lumen.tangents, lumen.n_points,
                   lumen.half_width, diag, self.model_substeps, self.model_substep)
            finite = np.all(np.isfinite(st), axis=1) & np.all(np.isfinite(diag), axis=1)
            d = np.where(finite[:, None], diag, 0.0)
            side_rms = np.sqrt(np.maximum(d[:, LP.D_N_SIDE2_INT], 0.0) / T)
            excess = (d[:, LP.D_N_EXCESS_INT] / (T * c.n_s)
                      + np.maximum(0.0, side_rms - c.side_limit) / c.n_s)
            step = (rw.tracking_weight * d[:, LP.D_E2_INT] / (T * es2)
                    + rw.normal_weight * d[:, LP.D_N2_INT] / (T * n_s2)
                    + rw.side_weight * d[:, LP.D_N_SIDE2_INT] / (T * n_s2)
                    + rw.action_rate_weight * np.sum((a[:, j] - prev) ** 2, axis=1)
                    + rw.cost_weight * excess)
            dist_m = np.hypot(st[:, LP.S_X] - st[:, LP.S_X_M], st[:, LP.S_Y] - st[:, LP.S_Y_M])
            along = d[:, LP.D_ALONG]
            lost = ~finite | (dist_m > self.lost_distance) | ~((along >= 0.0) & (along <= L))
            beyond = np.maximum(0.0, dist_m - self.reach) / rw.error_scale  # the planner-only reach penalty
            step += rw.lost_weight * beyond * beyond
            step = np.where(finite, step, 0.0) + np.where(lost, rw.lost_weight * (c.max_frames - fr), 0.0)
            cost += np.where(alive, step, 0.0)
            alive &= ~lost
            if not finite.all():
                st[~finite] = self.start  # keep the batch finite (the kernel indexes by the state's segment)
            prev = a[:, j]
            if not alive.any():
                break
        return cost

    # ------------------------------------------------------------------------------------------ policy
    def initial_state(self, n: int = 1) -> np.ndarray:
        """The nominal sequence at an episode start (1, H, 4): the magnet under the reference's next H points,
        yaw and tilt held at the env's current drive setpoints."""
        if n != 1:
            raise UserInputError(f"LumenMPPI plans for one env, got a batch of {n} observations")
        c = self.core
        refs = self._references(int(c.frame[0]), self._lumen())
        nom = np.empty((1, self.H, 4))
        nom[0, :, :2] = refs[1:, :2]
        nom[0, :, 2:] = c.command[0, 2:]
        return np.clip(nom / self.range, -1.0, 1.0)

    def prior(self, nominal: np.ndarray) -> np.ndarray:
        """(H, 4): the proposal of mode 1's P term held over the horizon, the magnet at the reference's next H
        points plus the MO's current error to the reference (k_p = 1, ``lumen_modes.LumenMode1``), yaw and tilt
        the nominal's. It proposes what frees an MO held back (a wall, a bend) that the nominal's small noise
        cannot reach."""
        c = self.core
        refs = self._references(int(c.frame[0]), self._lumen())
        err = refs[0, :2] - c.state[0, [LP.S_X, LP.S_Y]]
        out = nominal.copy()
        out[:, :2] = (refs[1:, :2] + err) / self.range[:2]
        return np.clip(out, -1.0, 1.0)

    def plan(self, nominal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One MPPI update of ``nominal`` (H, 4) from the env's current state: (the new nominal (H, 4), the
        sampled costs (K,))."""
        w = self.rng.standard_normal((self.K, self.H, 4))
        eps = np.empty_like(w)
        b, g = self.smoothing, math.sqrt(1.0 - self.smoothing ** 2)
        eps[:, 0] = w[:, 0]
        for j in range(1, self.H):  # AR(1) in time: stationary std 1, correlation b per frame
            eps[:, j] = b * eps[:, j - 1] + g * w[:, j]
        eps *= self.sigma
        eps[0] = 0.0  # the nominal itself is always one of the samples
        mean = np.broadcast_to(nominal, (self.K, self.H, 4)).copy()
        n_prior = int(round(self.prior_fraction * self.K))
        if n_prior:
            mean[1:1 + n_prior] = self.prior(nominal)  # sample 1 is the prior itself (eps[1] = 0 below)
            eps[1] = 0.0
        u = np.clip(mean + eps, -1.0, 1.0)
        S = self.rollout_costs(u)
        w = np.exp(-(S - S.min()) / self.lam)
        w /= w.sum()
        self.last_costs, self.last_weights = S, w
        return np.einsum("k,kha->ha", w, u), S

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        obs2 = np.atleast_2d(obs)
        if obs2.shape[0] != 1:
            raise UserInputError(f"{self.name} plans for one env, got a batch of {obs2.shape[0]} observations")
        if obs2.shape[1] != len(self.core.layout):
            raise UserInputError(f"{self.name}: observation has {obs2.shape[1]} entries, the env's layout "
                                 f"{len(self.core.layout)}: give this env's observation")
        if self.core.arrays[0] is None:
            raise RuntimeError("call env.reset() before predict()")
        restart = state is None or (episode_start is not None and bool(np.asarray(episode_start).reshape(-1)[0]))
        if restart:
            nom = self.initial_state(1)[0]
        else:
            nom = np.array(state, dtype=np.float64, copy=True)
            if nom.shape != (1, self.H, 4) or not np.all(np.isfinite(nom)):
                raise UserInputError(f"{self.name}: state has shape {nom.shape}, expected (1, {self.H}, 4) finite; "
                                     "pass the state returned by the previous predict() or None")
            nom = nom[0]
        nom, _ = self.plan(nom)
        act = nom[0].astype(np.float32)
        nxt = np.empty_like(nom)
        nxt[:-1] = nom[1:]
        nxt[-1] = nom[-1]
        c = self.core
        refs = self._references(int(c.frame[0]) + 1, self._lumen())
        nxt[-1, :2] += (refs[-1, :2] - refs[-2, :2]) / self.range[:2]  # the tail follows the reference
        nxt = np.clip(nxt, -1.0, 1.0)[None]
        return (act if single else act[None]), nxt


def run_episode(env, controller: str, seed: int, kw: dict) -> dict:
    """One episode of seed ``seed`` on ``env`` (a gym.make of a MagNav-Lumen id) by LumenMPPI (planner seed =
    episode seed, ``kw`` its arguments) or ``"mode1"``: ``info["metrics"]``, lost, steps and the controller's
    predict time per step (wall clock and process CPU)."""
    import time

    from .lumen_modes import LumenMode1

    pol = LumenMPPI(env, seed=seed, **kw) if controller == "mppi" else LumenMode1(env)
    obs, _ = env.reset(seed=seed)
    state, start, steps, spent, cpu = None, np.ones(1, dtype=bool), 0, 0.0, 0.0
    while True:
        t0, c0 = time.perf_counter(), time.process_time()
        act, state = pol.predict(obs, state, start, True)
        spent += time.perf_counter() - t0
        cpu += time.process_time() - c0
        start[:] = False
        obs, _, te, tr, info = env.step(act)
        steps += 1
        if te or tr:
            break
    return {"id": env.spec.id if env.spec is not None else "?", "controller": controller, "seed": seed,
            **{key: float(v) for key, v in info["metrics"].items()}, "lost": bool(info["lost"]), "steps": steps,
            "ms_per_step": 1e3 * spent / steps, "cpu_ms_per_step": 1e3 * cpu / steps}


def summary_table(rows: list[dict]) -> str:
    """A markdown table of result rows (``main``'s JSON lines): per id and controller, the number of trials,
    successes, losses and the means (min-max of ms/step)."""
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["id"], r["controller"]), []).append(r)
    out = ["| id | controller | trials | success | lost | Er mm | ErMax mm | cross mm | NMax uN | N_rms uN | "
           "N_side_max uN | wall ms/step (min-max) | cpu ms/step |", "|---" * 13 + "|"]
    for (env_id, ctl), g in sorted(groups.items(), key=lambda kv: (kv[0][0], kv[0][1])):
        m = {k: float(np.mean([r[k] for r in g])) for k in ("Er", "ErMax", "cross_rms", "NMax", "N_rms",
                                                           "N_side_max", "ms_per_step", "cpu_ms_per_step")}
        ms = [r["ms_per_step"] for r in g]
        out.append(f"| {env_id} | {ctl} | {len(g)} | {sum(r['success'] for r in g):.0f} | "
                   f"{sum(r['lost'] for r in g)} | {m['Er'] * 1e3:.3f} | {m['ErMax'] * 1e3:.3f} | "
                   f"{m['cross_rms'] * 1e3:.3f} | {m['NMax'] * 1e6:.3f} | {m['N_rms'] * 1e6:.3f} | "
                   f"{m['N_side_max'] * 1e6:.3f} | {m['ms_per_step']:.1f} ({min(ms):.1f}-{max(ms):.1f}) | "
                   f"{m['cpu_ms_per_step']:.2f} |")
    return "\n".join(out)


def main(argv=None) -> int:
    """``python -m magnav_gym.controllers.lumen_mppi --episodes 20 --out results.jsonl``: LumenMPPI (or
    ``--controller mode1``) on the registered MagNav-Lumen ids, one JSON line per episode appended to ``--out``
    (so runs over seed ranges can be merged), then the summary table; ``--table FILE ...`` only prints the table
    of earlier runs."""
    import argparse
    import json

    import magnav_gym  # noqa: F401 - registers the ids
    from ..registration import LUMEN_TASKS

    ap = argparse.ArgumentParser(description="LumenMPPI on the registered MagNav-Lumen tasks")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0, help="first episode seed (the planner's seed is the same)")
    ap.add_argument("--ids", nargs="*", default=list(LUMEN_TASKS))
    ap.add_argument("--controller", choices=("mppi", "mode1"), default="mppi")
    ap.add_argument("--samples", type=int, default=DEFAULTS["samples"])
    ap.add_argument("--horizon", type=int, default=DEFAULTS["horizon"])
    ap.add_argument("--out", help="append one JSON line per episode to this file")
    ap.add_argument("--table", nargs="+", metavar="FILE", help="print the summary of earlier --out files and stop")
    ap.add_argument("--same-seeds", action="store_true",
                    help="with --table: keep only the (id, seed) episodes that every controller in the files ran")
    a = ap.parse_args(argv)
    if a.table:
        rows = [json.loads(line) for f in a.table for line in open(f) if line.strip()]
        if a.same_seeds:
            have: dict = {}
            for r in rows:
                have.setdefault((r["id"], r["seed"]), set()).add(r["controller"])
            every = {r["controller"] for r in rows}
            rows = [r for r in rows if have[(r["id"], r["seed"])] == every]
        print(summary_table(rows))
        return 0
    if a.episodes < 1:
        raise SystemExit("--episodes must be >= 1")
    import gymnasium as gym

    rows = []
    kw = {"samples": a.samples, "horizon": a.horizon}
    envs = {env_id: gym.make(env_id) for env_id in a.ids}
    for seed in range(a.seed, a.seed + a.episodes):  # seed-major: a run cut short covers every id alike
        for env_id, env in envs.items():
            r = run_episode(env, a.controller, seed, kw)
            rows.append(r)
            if a.out:
                with open(a.out, "a") as fh:
                    fh.write(json.dumps(r) + "\n")
    print(summary_table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
