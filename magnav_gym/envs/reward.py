"""Named reward terms; their sum is the reward (tested). The same names go to ``info["reward/<name>"]``.

Per control frame of length T_c, with the integrals accumulated over the physics substeps:

    tracking      = -w_e * [(1/T_c) int (e / e_s)^2 dt]^(p/2)      e = x* - x, e_s = 1 mm, p = 2 by default
    normal_force  = -w_N * (1/T_c) int (N / N_s)^2 dt              N_s = 1 uN (x force scale, Profile R)
    action_rate   = -w_u * |a_k - a_{k-1}|^2                       a in [-1, 1]^2
    lost          = -w_l * (K - k)   once, at the frame k where the MO is lost (K = frames per episode)
    excess        = -w_c * cost       a fixed-weight penalty on the safety cost (an exact penalty for N <= N_max)
    cost (info)   = (1/T_c) int max(0, N - N_max) dt / N_s           N_max = 3 uN (paper T1)

The tracking power p changes only the shape of the tracking term: p = 2 is the mean square error over the
frame (the default), p = 1 its root, i.e. the frame's RMS error in units of e_s. Near the reference, where
errors are a fraction of e_s, p = 1 charges small errors more (its slope does not vanish at e = 0) and
large ones less than p = 2 does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from ..params import ParameterError

TERMS = ("tracking", "normal_force", "action_rate", "lost", "excess")


def _f(default, unit, doc=""):
    return field(default=default, metadata={"unit": unit, "doc": doc})


@dataclass(frozen=True)
class RewardParams:
    tracking_weight: float = _f(1.0, "-", "w_e")
    error_scale: float = _f(1e-3, "m", "e_s")
    tracking_power: float = _f(2.0, "-", "p: the tracking term is -w_e (mean square of e/e_s over the frame)^(p/2); "
                               "2 is the mean square, 1 the RMS (a term linear in the error)")
    normal_weight: float = _f(0.5, "-", "w_N")
    normal_scale: float = _f(1e-6, "N", "N_s in Profile P; multiplied by the profile's force scale")
    action_rate_weight: float = _f(0.1, "-", "w_u")
    normal_limit: float = _f(3e-6, "N", "N_max of the safety cost in Profile P (paper T1); x force scale")
    lost_weight: float = _f(0.0, "-", "w_l: per frame not run when the MO is lost (termination); with "
                            "negative rewards, 0 lets an agent end an episode early by losing the MO")
    cost_weight: float = _f(0.0, "-", "w_c: weight of the safety cost in the reward (0: the cost is only "
                            "reported in info, for constrained RL)")

    def validate(self) -> None:
        for k in ("tracking_weight", "normal_weight", "action_rate_weight", "lost_weight", "cost_weight"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(f"reward.{k} = {v}: must be >= 0")
        for k in ("error_scale", "normal_scale", "normal_limit"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise ParameterError(f"reward.{k} = {v}: must be > 0")
        if not (math.isfinite(self.tracking_power) and 0.5 <= self.tracking_power <= 4.0):
            raise ParameterError(f"reward.tracking_power = {self.tracking_power}: must be in [0.5, 4] "
                                 "(2: mean square error, 1: RMS error)")


def weights(p: RewardParams, force_scale: float) -> np.ndarray:
    """(w_e, e_s, w_N, N_s, w_u, w_l, w_c, p) as the kernel takes them; N_s scaled by the profile's force scale."""
    return np.array([p.tracking_weight, p.error_scale, p.normal_weight, p.normal_scale * force_scale,
                     p.action_rate_weight, p.lost_weight, p.cost_weight, p.tracking_power])


@nb.njit(cache=True)
def frame_terms(e2_int, n2_int, n_excess_int, da2, period, w):
    """(tracking, normal_force, action_rate, excess, cost) of one env for one frame (formulas above)."""
    ms = e2_int / (period * w[1] * w[1])
    tracking = -w[0] * (ms if w[7] == 2.0 else ms ** (0.5 * w[7]))
    normal = -w[2] * n2_int / (period * w[3] * w[3])
    rate = -w[4] * da2
    cost = n_excess_int / (period * w[3])
    return tracking, normal, rate, -w[6] * cost, cost
