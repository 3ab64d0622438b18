"""The scripted controller under a residual action space (``action.residual``; ``envs/spaces.py``).

With ``action.residual: mode3`` the env applies clip(a_mode3 + residual_scale * a, -1, 1): the agent learns a
correction to the paper's mode 3 rather than a whole controller (residual RL: Silver et al. 2018, Johannink
et al. 2019). The base controller is the same ``Mode3`` as the scripted policy, with its nominal internal model,
and it sees only measurements: its own absolute-frame observation of the camera, the encoders and the
reference, built from the env's buffers exactly as the agent's observation is. Its memory (smoothing buffer,
integrator, last inverse solution) is one row per env, reset with the env.

Mode 3 solves for the tilt in a window around the encoder's (``inverse.py``), so it keeps the branch it starts
on: start the magnet tilted (``termination.initial_theta``, e.g. 1.4 rad as the shipped training envs do, or
``Mode3(config).reset_options()``). From MagNav-v0's flat magnet it stays on the high-load branch (Er 16 mm,
NMax 2.5 uN on seed 0, against 1.25 mm and 1.09 uN from 1.4 rad), as the scripted ``Mode3`` does.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..config import EnvConfig
from ..envs.spaces import ObservationLayout
from .modes import _SP_TH, _SP_X, make_policy


class ResidualBase:
    """Base actions for N envs; ``actions(obs, command)`` takes the base layout's observation (N, L) and
    the setpoints now in force (N, 2), and returns (N, 2) actions in the env's action mapping."""

    def __init__(self, config: EnvConfig, n: int):
        # only the entries mode 3 reads (no preview, no history): this observation is built every step
        own = replace(config,
                      observation=replace(config.observation, frame="absolute", preview_frames=(), history_frames=()),
                      action=replace(config.action, residual="none"))
        self.policy = make_policy(config.action.residual, own)
        self.layout: ObservationLayout = self.policy.layout
        self.scale = config.action.residual_scale
        self.state = self.policy.initial_state(n)

    def reset(self, idx: np.ndarray) -> None:
        self.state[idx] = self.policy.initial_state(len(idx))

    def actions(self, obs: np.ndarray, command: np.ndarray) -> np.ndarray:
        # the controller's setpoint bookkeeping follows what the env really applied (base + residual)
        self.state[:, _SP_X] = command[:, 0]
        self.state[:, _SP_TH] = command[:, 1]
        act, self.state = self.policy.predict(obs, self.state)
        return np.asarray(act, dtype=np.float64)
