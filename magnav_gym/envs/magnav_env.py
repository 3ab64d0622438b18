"""MagNav-v0: the single Gymnasium environment (a thin shell over ``MagNavCore`` with N = 1)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from ..config import EnvConfig, make_config, to_dict
from ..params import UserInputError
from ..physics import plant as P
from .core import MagNavCore


def warn_if_cut(core: MagNavCore, max_episode_steps: int, registered: bool = False) -> None:
    """Warn when a time limit ends episodes before the scenario's horizon."""
    if max_episode_steps < core.max_frames:
        import warnings

        what = "the registered max_episode_steps" if registered else "max_episode_steps"
        warnings.warn(f"{what} = {max_episode_steps} ends episodes before the scenario's horizon "
                      f"({core.max_frames} frames = {core.max_frames * core.period:.1f} s): pass "
                      f"max_episode_steps={core.max_frames} to gym.make (or make_vec) to run the whole reference"
                      + (" (ignore this if you did)" if registered else ""), stacklevel=3)


class MagNavEnv(gym.Env):
    r"""
    ## Description

    A 1 mm-radius silicone sphere with iron particles (the MO) lies on the floor of a fluid-filled channel.
    A 20 mm cubic permanent magnet 22.5 mm below the MO centre is moved along the channel axis x and tilted
    about the y axis by two DC-motor drives; its field gradient drags the MO (Guerra et al., "Low-Load
    endoluminal navigation with a magnetically actuated medical soft microrobot", Front. Med. Technol.
    2026; model reconstructed in ``docs/model.md``). The task: make the MO follow a reference x*(t) while pressing it
    against the wall as little as possible -- the normal force N is both a reward penalty and a safety cost.

    Frames: x along the channel, z up (the wall normal), y = z x x; the wall is at z = 0. Units are SI
    (m, rad, N, s). The agent acts once per camera frame (30 Hz by default, the paper's vision-rate loop);
    the physics runs ``substeps`` substeps of ``substep`` seconds inside each step (``env.unwrapped.clocks``).

    ## Action Space

    ``Box(-1, 1, (2,), float32)``. Mapped in ``envs/spaces.py`` (the only place) to drive setpoints, which
    the simulated drives (Eq. 10 DC motors with inductance under position control, or a first-order lag)
    then realise with their own dynamics and limits (24 V, travel +-60 mm):

    | Num | Action   | absolute mode (default)          | incremental mode (``action.mode``)        |
    |-----|----------|----------------------------------|-------------------------------------------|
    | 0   | a_x      | x_m_ref = a_x * 0.06 m           | x_m_ref += a_x * 4 mm per step            |
    | 1   | a_theta  | theta_ref = a_theta * pi/2 rad   | theta_ref += a_theta * 0.267 rad per step |

    Out-of-range actions are clipped to [-1, 1]; NaN or infinite actions raise ``ValueError``.
    With ``action.residual: mode3`` the action is a correction: the env applies
    clip(a_mode3 + residual_scale * a, -1, 1), where a_mode3 is the paper's mode 3 run inside the env on the
    measurements (``controllers/residual.py``); a = 0 is mode 3 exactly.

    ## Observation Space

    ``Box(-10, 10, (n,), float32)``: what the rig measures, each entry = physical value / scale (clipped).
    Index by name with ``env.unwrapped.obs_index["x_cam"]``; ``env.unwrapped.layout.unscale(obs)`` gives SI.

    | Num | Name              | Measured by                          | Unit | Scale     |
    |-----|-------------------|--------------------------------------|------|-----------|
    | 0   | x_cam             | camera, sigma 5e-5 m, camera rate    | m    | 0.02      |
    | 1   | phi_cam           | camera (markers), r*phi, sigma r*0.02| m    | 0.02      |
    | 2   | x_m               | linear encoder                       | m    | 0.02      |
    | 3   | theta_m           | rotary encoder                       | rad  | pi/2      |
    | 4   | x_ref             | reference x*(t)                      | m    | 0.02      |
    | 5   | x_ref_dot         | reference speed                      | m/s  | 0.04      |
    | 6-7 | x_ref_ahead_5/_10 | x* 5 and 10 frames ahead (preview)   | m    | 0.02      |
    | 8   | prev_action_x     | the last action                      | -    | 1         |
    | 9   | prev_action_theta | the last action                      | -    | 1         |

    ``observation.history_frames: [j, ...]`` adds ``dx_cam_j`` = x_cam(t) - x_cam(t - j frames) (m, scale
    2 mm) before the previous actions. With ``plant.sensor.latency_frames = L`` every camera entry is L frames
    old (any L in 0..300; randomisable per episode). The true state, N and the contact regime are hidden
    (they are in ``info``).

    ``observation.frame: relative`` replaces the world-frame positions by offsets from the camera's MO
    position, so that a controller does not depend on where in the channel the task happens (the plant is
    translation invariant along x between the stage ends):

    | Name                 | Value                                        | Unit | Scale |
    |----------------------|----------------------------------------------|------|-------|
    | e_cam                | x*(t) - x_cam                                | m    | 0.01  |
    | x_m_rel              | x_m (encoder) - x_cam                        | m    | 0.01  |
    | theta_m              | magnet tilt, encoder                         | rad  | pi/2  |
    | x_ref_dot            | reference speed                              | m/s  | 0.04  |
    | ahead_k              | x*(t + k frames) - x*(t), per preview frame  | m    | 0.01  |
    | dx_cam_j             | as above, per history frame                  | m    | 0.002 |
    | cmd_x_rel            | linear-drive setpoint - encoder              | m    | 0.01  |
    | cmd_theta_rel        | tilt setpoint - encoder                      | rad  | pi/2  |
    | prev_action_x/_theta | the last action                              | -    | 1     |

    The paper's scripted controllers need the absolute frame.

    ## Rewards

    ``r = tracking + normal_force + action_rate + lost + excess`` (``envs/reward.py``), with the integrals
    taken over the physics substeps of the step (T_c = control period):

    * ``tracking = -1.0 * (1/T_c) int ((x* - x) / 1 mm)^2 dt`` (with ``reward.tracking_power: p``, this mean
      square to the power p/2: p = 1 charges the frame's RMS error, linearly)
    * ``normal_force = -0.5 * (1/T_c) int (N / 1 uN)^2 dt``
    * ``action_rate = -0.1 * |a_k - a_{k-1}|^2``
    * ``lost = -w_l * (frames left in the horizon)``, once, when the MO is lost (``reward.lost_weight``,
      0 in MagNav-v0: with rewards that are all negative, set it when training, or losing the MO ends an
      episode's penalties early and an agent learns to do it)
    * ``excess = -w_c * cost`` (``reward.cost_weight``, 0 by default: the cost is then only reported)

    Each term is in ``info["reward/<name>"]``. ``info["cost"]`` = (1/T_c) int max(0, N - N_limit) dt / N_s,
    the mean excess of N over ``reward.normal_limit`` (3 uN, the paper's N_max; 1 uN in MagNav-LowLoad-v0)
    during the step, in units of N_s = ``reward.normal_scale`` x the profile's force scale, i.e. in uN in
    Profile P and in units of about 100 uN in Profile R. The safety cost for constrained RL (the 6-tuple
    step of safety-gymnasium: ``magnav_gym.wrappers.CostStepWrapper``; the episode budget:
    ``env.unwrapped.cost_budget``). Per step, a good controller scores O(1) (mode 3: about -2 per step
    in MagNav-v0); a random policy about -260 (the reference scores per task are in the README).

    ## Starting State

    MO at rest at x = 0 on the wall, magnet at x_m = 0 with tilt ``termination.initial_theta`` (0), drives
    at rest, t = 0. With randomisation on (default), each reset draws Table 1's multiplicative Gaussian
    perturbations (sigma = 0.1) of mu_F, k_frD and the drive coupling, plus k_r0.

    ## Episode End

    * Termination: the MO is lost (|x - x_m| > 20 mm, ``info["lost"]``), or the state became non-finite
      (``info["nonfinite"]``).
    * Truncation: the scenario's horizon (12 s = 360 steps at 30 Hz in MagNav-v0; each registered task's
      ``max_episode_steps`` equals its horizon, and a registered limit shorter than an overridden horizon is
      warned about; ``info["metrics"]`` comes at either end).

    ## Info

    ``reward/<term>``, ``cost``, ``normal_force`` (N at the end of the step), ``normal_force_max``,
    ``regime`` (0 rest, 1 slide, 2 roll, 3 roll with slip), ``x_ref``, ``state`` (true state, layout
    ``physics.plant.STATE_FIELDS``), ``step_log`` (the step's row of ``DIAG_FIELDS``, input of
    ``metrics.compute``), ``lost``, ``nonfinite``; at the end of an episode ``metrics`` (``metrics.KEYS``).
    Values are NumPy scalars. ``reset`` returns ``state``: every key of the reset info is in every step
    info too (torchrl's ``GymEnv(..., num_envs=n)`` and Gymnasium's vector envs merge reset infos into step
    infos at autoresets and need that). The episode's sampled parameter values and reference row
    (``physics.reference``) are attributes: ``env.unwrapped.perturbation`` (a dict) and
    ``env.unwrapped.reference``, as ``get_attr("perturbation")`` / ``get_attr("reference")`` in the vector
    envs (0.1.0 and the first 0.2.0 builds had them in the reset info).

    ## Registered tasks

    | id | setting (``configs/tasks/``) | steps |
    |----|------------------------------|-------|
    | MagNav-v0 | the paper's Monte Carlo setting: x* = 18 mm sin(2 pi 0.25 t), Table 1 perturbations | 360 |
    | MagNav-Table4-v0 | Table 4's reference x* = -30 mm sin(1.26 t), Table 1 perturbations | 360 |
    | MagNav-Bench-v0 | the bench reference x* = -18 mm sin(0.62 t), two periods | 609 |
    | MagNav-Random-v0 | a reference drawn per episode from the training families | 360 |
    | MagNav-Robust-v0 | Monte Carlo reference, sigma 0.3 perturbations, 2x camera noise, 1 frame latency | 360 |
    | MagNav-ProfileR-v0 | Profile R (physical, forces x100) with Kelvin-Voigt contact | 360 |
    | MagNav-LowLoad-v0 | Monte Carlo setting with a 1 uN normal-force limit; cost budget 1 per episode | 360 |

    ## Arguments

    ```python
    import gymnasium as gym, magnav_gym
    env = gym.make("MagNav-v0")                                  # Profile P, Table 1 Monte Carlo scenario
    env = gym.make("MagNav-v0", scenario="sim", profile="R")     # presets: scenarios.SCENARIOS
    env = gym.make("MagNav-v0", config="configs/env/mc.yaml")    # a YAML config (strict keys)
    env = gym.make("MagNav-v0", overrides={"plant.sensor.latency_frames": 1, "action.mode": "incremental"})
    env.reset(seed=0, options={"perturbation": {"contact.rolling_k0": 1.2e-4}})  # replay a fixed plant
    ```

    ``render_mode="rgb_array"`` draws the channel, the MO (coloured by regime), the tilted magnet, the force
    arrow, the normal-force gauge and the reference marker.

    ## Version History

    * v0: initial release (Profile P default; constraint contact; DC drives; 30 Hz camera). Since then,
      without changing any number of v0's default setting: registered tasks with horizon-consistent time
      limits; reference shapes and families; the relative observation frame, camera history and latency of
      any length; the ``lost`` and ``excess`` reward terms (0 by default); NumPy info values; the camera
      noise of a reset is drawn from the env's own stream (in 0.1.0 a reset could shift later frames onto
      another env's noise: trained policies of 0.1.0 saw slightly different noise; evaluations did not);
      ``sensor.processing_delay`` and ``drive.setpoint_bandwidth`` (off by default), with four more entries
      at the end of ``info["state"]`` (``physics.plant.STATE_FIELDS``: the command in force and the
      filtered setpoints); the residual action space (``action.residual``) and the tracking term's power
      (``reward.tracking_power``), both off by default; the reset info holds only keys of the step info
      (``perturbation`` and ``reference`` moved to attributes), so that torchrl's batched ``GymEnv`` runs.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, config: EnvConfig | dict | str | None = None, *, profile: str | None = None,
                 scenario: str | None = None, overrides: dict[str, Any] | None = None,
                 render_mode: str | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise UserInputError(f"render_mode {render_mode!r} is not supported; use 'rgb_array' or None")
        self.config = make_config(config, profile_name=profile, scenario_name=scenario, overrides=overrides)
        self.core = MagNavCore(self.config, 1)
        self.observation_space = self.core.observation_space
        self.action_space = self.core.action_space
        self.layout = self.core.layout
        self.obs_index = self.layout.index
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, render_fps=round(self.config.plant.sensor.camera_rate))
        self._needs_reset = True
        self._limit: int | None = None  # frames to the episode's end (set at the first reset)

    @property
    def cost_budget(self) -> float | None:
        """The episode cost budget of the registered task (``registration.COST_BUDGETS``), if it has one."""
        from ..registration import COST_BUDGETS

        return COST_BUDGETS.get(getattr(self.spec, "id", None)) if self.spec is not None else None

    @property
    def perturbation(self) -> dict:
        """The parameter values sampled (or passed in ``options``) at the last reset."""
        return dict(self.core.perturbation[0])

    @property
    def reference(self):
        """The reference row of the current episode (``physics.plant.REFERENCE_FIELDS``)."""
        return self.core.reference[0].copy()

    @property
    def clocks(self) -> dict[str, float]:
        """Control period, camera period, physics substep (s) and substeps per step."""
        return {"control_period": self.core.period, "camera_period": self.core.period,
                "substep": self.core.substep, "substeps": self.core.substeps,
                "horizon": self.config.scenario.horizon}

    def resolved_config(self) -> dict:
        """The resolved config as plain data (write it with ``yaml.safe_dump``)."""
        return to_dict(self.config)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._needs_reset = True  # stays so if the reset fails (bad options): no half-reset episode steps on
        if self._limit is None:
            self._limit = self.core.max_frames
            registered = gym.registry.get(self.spec.id) if self.spec is not None else None
            if registered is not None and registered.max_episode_steps:
                # gym.make's TimeLimit will cut the episode there: warn if that is before the horizon
                warn_if_cut(self.core, registered.max_episode_steps, registered=True)
                self._limit = min(self._limit, registered.max_episode_steps)
        obs, info = self.core.reset_env(0, seed, options)
        self._needs_reset = False
        return obs, {"state": info["state"]}  # only keys the step info has too (see Info)

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (and after an episode ended or a reset failed)")
        obs, rew, terminated, truncated, info = self.core.step_single(action)
        # the episode's end: its horizon, or the registered time limit (gym.make's TimeLimit cuts there); with
        # another max_episode_steps passed to gym.make, read env.unwrapped.episode_metrics() at the end
        if terminated or truncated or self.core.frame[0] >= self._limit:
            info["metrics"] = self.episode_metrics()
            self._needs_reset = terminated or truncated
        return obs, rew, terminated, truncated, info

    def episode_metrics(self) -> dict:
        """``metrics.KEYS`` of the episode so far (NumPy scalars)."""
        return {k: v[0] for k, v in self.core.episode_metrics([0]).items()}

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from .render import render_frame

        c, p = self.core, self.core.params[0]
        s, d = c.state[0], c.diag[0]
        return render_frame(x=s[P.S_X], x_m=s[P.S_X_M], theta_m=s[P.S_THETA_M], x_ref=d[P.D_X_REF],
                            normal_force=d[P.D_N], force_x=d[P.D_F_MX], force_z=d[P.D_F_MZ],
                            n_limit=c.n_limit, force_scale=1e-6 * c.force_scale, radius=p.mo.radius,
                            magnet_side=p.magnet.side_z, depth=p.magnet.depth, regime=int(d[P.D_REGIME]),
                            t=s[P.S_T])
