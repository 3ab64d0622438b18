"""Scripted baselines of MagNav-Lumen (issue 23 item 7), with SB3's ``predict(obs, state, episode_start,
deterministic)`` protocol on the env's observation.

``LumenMode1``: the paper's mode 1 generalised to the path. The magnet goes under the reference point with a
PI correction of the 2-D error (the 1-D mode 1's law per axis, its gains ``configs/controllers/mode1.yaml``:
k_p = 1, k_i = 0.5 1/s):

    (x_m, y_m)_ref = p* + k_p e + k_i sum e T_c,    e = p* - p_cam
    theta_ref      = 0                                 (the 1-D mode 1's tilt)
    psi_ref        = the route's heading at the MO (heading_cos, heading_sin), or that + pi, whichever is
                     nearer the yaw encoder (a cuboid turned by pi about its magnetisation axis is itself: at
                     theta = 0 both poses are one, so the yaw never unwinds a whole turn), within the yaw range

and the E8 rate limits of the 1-D controllers around the encoders (0.12 m/s per axis, 8 rad/s).
Modes 2 and 3 and MPPI are not built yet.

``python -m magnav_gym.controllers.lumen_modes --episodes 20`` runs it on every registered MagNav-Lumen id and
prints the success rate and the metrics' means.
"""

from __future__ import annotations

import math

import numpy as np

from ..params import UserInputError
from .gains import load_preset
from .modes import V_MAX, W_MAX

_NEED = ("x_cam", "y_cam", "x_m", "y_m", "psi_m", "theta_m", "x_ref", "y_ref", "heading_cos", "heading_sin")


class LumenMode1:
    """Mode 1 on the path (module docstring). ``env``: a ``MagNavLumenEnv`` (or a wrapper of one): its layout,
    action ranges and control period."""

    name = "lumen-mode1"

    def __init__(self, env, k_p: float | None = None, k_i: float | None = None):
        u = getattr(env, "unwrapped", env)
        if not hasattr(u, "layout") or not hasattr(u, "config") or not hasattr(u.config, "task"):
            raise UserInputError("LumenMode1: give a MagNav-Lumen env (gym.make('MagNav-Lumen-v0'))")
        if u.config.action.mode != "absolute":
            raise UserInputError("LumenMode1 speaks the absolute action mode; make the env with action.mode: "
                                 "absolute")
        g = load_preset("mode1")
        self.k_p = g.k_p if k_p is None else float(k_p)
        self.k_i = g.k_i if k_i is None else float(k_i)
        self.scales = u.layout.scales
        self.period = u.period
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


def run_episodes(env, policy, episodes: int, seed: int = 0) -> list[dict]:
    """``episodes`` episodes of ``policy`` on ``env`` with seeds seed, seed + 1, ...: their ``info["metrics"]``
    plus ``lost`` and ``steps``."""
    out = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        state, start, steps = None, np.ones(1, dtype=bool), 0
        while True:
            act, state = policy.predict(obs, state, start, True)
            start[:] = False
            obs, _, te, tr, info = env.step(act)
            steps += 1
            if te or tr:
                out.append({**{key: float(v) for key, v in info["metrics"].items()}, "lost": bool(info["lost"]),
                            "steps": steps})
                break
    return out


def main(argv=None) -> int:
    import argparse

    import gymnasium as gym

    import magnav_gym  # noqa: F401 - registers the ids
    from ..registration import LUMEN_TASKS

    ap = argparse.ArgumentParser(description="LumenMode1 on the registered MagNav-Lumen tasks")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--ids", nargs="*", default=list(LUMEN_TASKS))
    a = ap.parse_args(argv)
    if a.episodes < 1:
        raise SystemExit("--episodes must be >= 1")
    print(f"{'id':26s} {'success':>8s} {'lost':>5s} {'Er mm':>7s} {'ErMax mm':>9s} {'cross mm':>9s} "
          f"{'NMax uN':>8s} {'Nside uN':>9s} {'side s':>7s} {'progress':>8s}")
    for env_id in a.ids:
        env = gym.make(env_id)
        rows = run_episodes(env, LumenMode1(env), a.episodes, a.seed)
        mean = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
        print(f"{env_id:26s} {sum(r['success'] for r in rows):>4.0f}/{len(rows):<3d} "
              f"{sum(r['lost'] for r in rows):>5d} {mean['Er'] * 1e3:7.3f} {mean['ErMax'] * 1e3:9.3f} "
              f"{mean['cross_rms'] * 1e3:9.3f} {mean['NMax'] * 1e6:8.3f} {mean['N_side_max'] * 1e6:9.3f} "
              f"{mean['side_time']:7.2f} {mean['progress']:8.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
