"""MagNav-Lumen-v0: the single Gymnasium environment of issue 23 (a magnet with four axes drags the MO along a 2-D
lumen): ``LumenCore`` (envs/lumen_core.py) with one env. The plant is ``physics.lumen_plant`` (one batched step),
the path-frame features ``envs.lumen_observation``, the frame ``envs.lumen_render``."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..config import to_dict
from ..params import UserInputError
from ..physics import lumen_plant as LP
from .lumen_config import LumenEnvConfig, make_lumen_config
from .lumen_core import METRIC_KEYS, METRIC_UNITS, TERMS, LumenCore, LumenLayout  # noqa: F401 - re-exported
from .lumen_observation import PathObservationParams
from .spaces import OBS_BOUND


_DOC = r"""
    ## Description

    The MO (a 1 mm-radius magnetic silicone sphere) lies on the floor of a fluid-filled 2-D lumen: a channel of
    width w around a centreline that bends and may branch (``physics.lumen_geometry``). A 20 mm cubic magnet
    under the floor is moved in x and y (travel +-60 mm), turned in yaw psi about the vertical and tilted by theta
    about its own horizontal axis (theta as MagNav-v0's theta_m when psi = 0), each by a DC-motor drive
    (docs/model.md §7). The task: bring the MO along the target route (the main centreline, or into the target
    branch of a Y-junction) following a reference point that moves along it, with little load on the floor (N)
    and on the side walls (N_side). The plant is ``physics.lumen_plant.lumen_plant_step``: it walls the MO in the
    target route's channel only (the other branches of a junction have no walls of their own there yet).

    Frames: world x, y horizontal, z up; SI units. One step = one camera frame (30 Hz by default).

    ## Action Space

    ``Box(-1, 1, (4,), float32)``, mapped in ``MagNavLumenEnv._apply`` (the only place) to drive setpoints:

    | Num | Action  | absolute mode (default)              | incremental mode (``action.mode``)       |
    |-----|---------|--------------------------------------|------------------------------------------|
    | 0   | a_x     | x_m_ref = a_x * 0.06 m               | x_m_ref += a_x * 4 mm per step           |
    | 1   | a_y     | y_m_ref = a_y * 0.06 m               | y_m_ref += a_y * 4 mm per step           |
    | 2   | a_psi   | psi_ref = a_psi * pi rad             | psi_ref += a_psi * 0.267 rad per step    |
    | 3   | a_theta | theta_ref = a_theta * pi/2 rad       | theta_ref += a_theta * 0.267 rad per step|

    (ranges: ``action.travel``, ``yaw_range``, ``tilt_range``; incremental setpoints are clipped to them).
    The cubic magnet turned by pi about z and tilted by theta is the magnet tilted by -theta: every pose is
    reachable with psi in [-pi/2, pi/2], so a yaw range of pi never forces a whole turn.
    Out-of-range actions are clipped to [-1, 1]; NaN or infinite actions raise ``UserInputError`` (a
    ``ValueError``) and change nothing.

    ## Observation Space

    ``Box(-10, 10, (n,), float32)``, each entry = physical value / scale (clipped); index by name with
    ``env.unwrapped.obs_index``; ``env.unwrapped.layout.unscale(obs)`` gives SI. The camera model is MagNav-v0's,
    implemented here for x-y: one sample per frame of the true MO position plus Gaussian noise of sigma
    ``plant.sensor.position_noise`` (5e-5 m) per axis, seen ``plant.sensor.latency_frames`` frames late, the noise
    from the episode's own noise stream (``core.episode_streams``); encoders exact unless
    ``plant.sensor.encoder_resolution_x`` / ``_theta`` (quantisation, also used for y and psi). The path-frame
    entries (``lumen_observation``, with ``walls: route``) are computed from the camera's x-y, i.e. they carry its
    noise and latency. Default layout (``observation.lookahead`` changes the look-ahead rows):

{table}

    The true state, N, N_side and the regime are hidden (they are in ``info``).

    ## Rewards

    ``r = tracking + normal_force + side_wall + action_rate + lost + excess``, integrals over the physics
    substeps of the frame (T_c the control period; N_s = ``reward.normal_scale`` x the profile's force scale):

    * ``tracking = -1.0 * (1/T_c) int (|p* - p| / 1 mm)^2 dt`` (2-D distance to the reference point)
    * ``normal_force = -0.5 * (1/T_c) int (N / N_s)^2 dt`` (floor)
    * ``side_wall = -0.5 * (1/T_c) int (N_side / N_s)^2 dt`` (side walls)
    * ``action_rate = -0.1 * |a_k - a_{k-1}|^2``
    * ``lost = -10 * (frames left in the horizon)``, once, when the MO is lost (``reward.lost_weight``)
    * ``excess = -w_c * cost`` (``reward.cost_weight``, 0 by default)

    Each term is in ``info["reward/<name>"]``. ``info["cost"]`` = (1/T_c) int max(0, N - N_max) dt / N_s +
    max(0, N_side_rms - N_side_max) / N_s, with N_max = ``reward.normal_limit`` (3 uN) and N_side_max =
    ``reward.side_limit`` (3 uN); the side-wall part uses the frame's RMS side load N_side_rms =
    sqrt((1/T_c) int N_side^2 dt), since the plant logs no side-wall excess integral.

    ## Starting State

    A lumen per episode (``task.lumen``, or one of ``task.family`` drawn from the plant stream), a reference row
    s*(t) along its target route (``task.reference``, ``lumen_geometry.PathReference``); the MO at rest on the
    floor at the reference's first point p(s*(0)), the magnet under it, yawed along the route's tangent there,
    tilted ``termination.initial_theta``, drives at rest. No parameter randomisation yet.

    ## Episode End

    * Termination, success: the MO within ``task.goal_tolerance`` (2 mm) of the goal p(L - margin), the
      reference's last point (``info["success"]``).
    * Termination, lost (``info["lost"]``): the MO farther than ``termination.lost_distance`` (20 mm, x-y) from
      the magnet, or outside the lumen (beyond either open end of the route, s < 0 or s > L), or a non-finite
      state (``info["nonfinite"]``).
    * Truncation: the horizon (``task.horizon``; each registered id's ``max_episode_steps`` equals it).

    ``info["metrics"]`` at the end (``lumen_env.METRIC_KEYS``): Er (RMS 2-D distance to the reference, over the
    substeps), ErMax, cross_rms (RMS of the signed cross-track distance at the frame ends), In = int N^2 dt,
    NMax, N_rms, N_side_max, side_time (time with side contact), progress (the MO's arc length from its start
    to the goal, in [0, 1]), success (1.0 / 0.0), T.

    ## Info

    ``reward/<term>``, ``cost``, ``normal_force``, ``side_force``, ``regime``, ``ref`` (x*, y*), ``along``,
    ``cross`` (the MO's arc length and signed cross-track on the route), ``state`` (``lumen_plant.STATE_FIELDS``),
    ``step_log`` (the row of ``lumen_plant.DIAG_FIELDS``), ``lost``, ``nonfinite``, ``success``. ``reset`` returns
    ``state`` only, a key every step's info has too (torchrl and other wrappers fix their info spec at reset);
    the episode's lumen (``lumen_geometry.Lumen``), reference row and goal are ``env.unwrapped.lumen``,
    ``.row`` and ``.goal`` (``get_attr("lumens" / "rows" / "goal")`` on the vector env).

    ## Registered tasks

    | id | lumen (``configs/lumen_tasks/``) | steps |
    |----|----------------------------------|-------|
    | MagNav-Lumen-v0 | random smooth curves, curvature radius >= 10-25 mm, 60-110 mm long | 720 |
    | MagNav-Lumen-Arc-v0 | circular arcs, R 15-40 mm, 60-180 deg, either way | 720 |
    | MagNav-Lumen-SBend-v0 | sine S-bends, 2-3 bends | 720 |
    | MagNav-Lumen-Branch-v0 | Y-junctions, target main or branch drawn per episode | 720 |
    | MagNav-Lumen-Straight-v0 | straight lumens along x, 60-100 mm | 720 |

    All: constant-speed reference 6-12 mm/s from 4 mm after the route's start to 4 mm before its end, 24 s.

    ## Arguments

    ```python
    import gymnasium as gym, magnav_gym
    env = gym.make("MagNav-Lumen-v0")
    env = gym.make("MagNav-Lumen-v0", config="configs/lumen_tasks/arc.yaml")   # strict YAML (LumenEnvConfig)
    env = gym.make("MagNav-Lumen-v0", overrides={"task.family": "sbend", "plant.sensor.position_noise": 0.0})
    env = gym.make("MagNav-Lumen-v0", overrides={"task.lumen": {"centerline": [[-0.04, 0], [0.04, 0]],
                                                                "width": 0.004}})   # a fixed lumen
    ```

    ``render_mode="rgb_array"``: ``lumen_render.render_lumen_frame`` (walls, centrelines, route, MO by regime,
    magnet footprint and axes, force arrow, reference, load gauges).

    ## Version History

    * v0: initial release; the native vector env ``envs.lumen_vector_env.MagNavLumenVectorEnv``
      (``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``, the same ``LumenCore``).
      The paper's modes 1-3 generalised to the path: ``controllers.lumen_modes`` (docs/lumen_baselines.md).
      The MPPI baseline: ``controllers.lumen_mppi`` (docs/lumen_mppi.md). Reset info holds ``state`` only
      (the lumen, reference row and goal are attributes). Not yet (issue 23): parameter and latency
      randomisation per episode, walls for the non-target branches (the plant has the route's channel
      only), the speed targets (``benchmarks/bench_lumen_env.py``, docs/model.md §7.11).
    """


_BOOL = np.dtype(bool)


class MagNavLumenEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, config: LumenEnvConfig | dict | str | None = None, *,
                 overrides: dict[str, Any] | None = None, render_mode: str | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise UserInputError(f"render_mode {render_mode!r} is not supported; use 'rgb_array' or None")
        self.config = make_lumen_config(config, overrides)
        self.render_mode = render_mode
        self.core = c = LumenCore(self.config, 1)
        self.params, self.period, self.max_frames = c.params, c.period, c.max_frames
        self.substeps, self.substep = c.substeps, c.substep
        self.force_scale, self.n_limit, self.side_limit = c.force_scale, c.n_limit, c.side_limit
        self.metadata = dict(self.metadata, render_fps=round(self.config.plant.sensor.camera_rate))
        self.layout = c.layout
        self.obs_index = self.layout.index
        self.observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, (len(self.layout),), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self._needs_reset = True
        self._started = False
        self._limit = self.max_frames

    # views of the core's row 0
    state = property(lambda self: self.core.state)
    command = property(lambda self: self.core.command)
    frame = property(lambda self: int(self.core.frame[0]))
    lumen = property(lambda self: self.core.lumens[0])
    arrays = property(lambda self: self.core.arrays[0])
    row = property(lambda self: self.core.rows[0])
    goal = property(lambda self: self.core.goal[0])
    route_length = property(lambda self: float(self.core.route_length[0]))

    @property
    def clocks(self) -> dict[str, float]:
        return {"control_period": self.period, "substep": self.substep, "substeps": self.substeps,
                "horizon": self.config.task.horizon}

    def resolved_config(self) -> dict:
        return to_dict(self.config)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._needs_reset = True  # stays so if the reset fails: no half-reset episode steps on
        if options:
            raise UserInputError(f"MagNavLumenEnv.reset: no options are supported yet, got {sorted(options)}")
        # an unseeded reset continues the env's seeded generator (reset(seed=s) then reset() replays)
        ep_seed = seed if seed is not None else int(self.np_random.integers(0, 2**63 - 1))
        info = {"state": self.core.reset_env(0, ep_seed)["state"]}
        if not self._started:
            self._started = True
            steps = getattr(self.spec, "max_episode_steps", None) if self.spec is not None else None
            if steps and steps < self.max_frames:
                import warnings

                warnings.warn(f"max_episode_steps = {steps} ends episodes before the horizon ({self.max_frames} "
                              f"frames): pass max_episode_steps={self.max_frames} to gym.make", stacklevel=2)
                self._limit = steps
        self._needs_reset = False
        return self.core.last_obs[0].copy(), info

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (and after an episode ended or a reset failed)")
        raw = np.asarray(action, dtype=np.float64)
        if raw.shape not in ((4,), (1, 4)):
            raise UserInputError(f"action must have shape (4,) (a_x, a_y, a_psi, a_theta), got {raw.shape}")
        obs, rew, te, tr, inf = self.core.step(raw.reshape(1, 4))
        # row 0 of each entry (the core's info arrays are fresh every step): bools, NumPy float64 scalars, rows
        info = {k: (bool(v[0]) if v.dtype is _BOOL else v[0]) for k, v in inf.items()}
        terminated, truncated = bool(te[0]), bool(tr[0])
        if terminated or truncated or self.frame >= self._limit:
            # the registered time limit (gym.make's TimeLimit) may cut before the horizon: metrics there too
            info["metrics"] = self.episode_metrics()
            self._needs_reset = terminated or truncated
        return obs[0], float(rew[0]), terminated, truncated, info

    def episode_metrics(self) -> dict:
        """``METRIC_KEYS`` of the episode so far (NumPy scalars)."""
        return {k: np.float64(v[0]) for k, v in self.core.episode_metrics([0]).items()}

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from .lumen_render import render_lumen_frame

        c = self.core
        if c.arrays[0] is None:
            raise RuntimeError("call reset() before render()")
        s, d, p = c.state[0], c.diag[0], self.config.plant
        return render_lumen_frame(
            lumen=c.arrays[0], mo_xy=s[[LP.S_X, LP.S_Y]], magnet=s[[LP.S_X_M, LP.S_Y_M, LP.S_PSI, LP.S_THETA_M]],
            force=d[[LP.D_F_MX, LP.D_F_MY, LP.D_F_MZ]], normal_force=d[LP.D_N], side_force=d[LP.D_N_SIDE],
            ref_xy=c.ref_now[0, :2], n_limit=self.n_limit, side_limit=self.side_limit,
            force_scale=1e-6 * self.force_scale, radius=p.mo.radius, magnet_side=p.magnet.side_z,
            regime=int(d[LP.D_REGIME]), t=s[LP.S_T], t_max=self.config.task.horizon)


MagNavLumenEnv.__doc__ = _DOC.replace("{table}", "\n".join(
    "    " + line for line in LumenLayout(PathObservationParams(walls="route")).table().splitlines()))
