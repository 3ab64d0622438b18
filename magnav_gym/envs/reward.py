"""Named reward terms; their sum is the reward (tested). The same names go to ``info["reward/<name>"]``.

Per control frame of length T_c, with the integrals accumulated over the physics substeps:

    tracking      = -w_e * (1/T_c) int (e / e_s)^2 dt              e = x* - x, e_s = 1 mm
    normal_force  = -w_N * (1/T_c) int (N / N_s)^2 dt              N_s = 1 uN (x force scale, Profile R)
    action_rate   = -w_u * |a_k - a_{k-1}|^2                       a in [-1, 1]^2
    cost (info, not reward) = (1/T_c) int max(0, N - N_max) dt / N_s     N_max = 3 uN (paper T1)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..params import ParameterError
from ..physics.plant import D_E2, D_N2, D_NEXC

TERMS = ("tracking", "normal_force", "action_rate")


def _f(default, unit, doc=""):
    return field(default=default, metadata={"unit": unit, "doc": doc})


@dataclass(frozen=True)
class RewardParams:
    tracking_weight: float = _f(1.0, "-", "w_e")
    error_scale: float = _f(1e-3, "m", "e_s")
    normal_weight: float = _f(0.5, "-", "w_N")
    normal_scale: float = _f(1e-6, "N", "N_s in Profile P; multiplied by the profile's force scale")
    action_rate_weight: float = _f(0.1, "-", "w_u")
    normal_limit: float = _f(3e-6, "N", "N_max of the safety cost in Profile P (paper T1); x force scale")

    def validate(self) -> None:
        for k in ("tracking_weight", "normal_weight", "action_rate_weight"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(f"reward.{k} = {v}: must be >= 0")
        for k in ("error_scale", "normal_scale", "normal_limit"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise ParameterError(f"reward.{k} = {v}: must be > 0")


def reward_terms(diag: np.ndarray, actions: np.ndarray, prev_actions: np.ndarray, period: float,
                 p: RewardParams, force_scale: float) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """(terms, cost) for a batch: each term and the cost have shape (N,). ``force_scale`` is 1 in Profile P."""
    ns = p.normal_scale * force_scale
    terms = {
        "tracking": -p.tracking_weight * diag[:, D_E2] / (period * p.error_scale**2),
        "normal_force": -p.normal_weight * diag[:, D_N2] / (period * ns * ns),
        "action_rate": -p.action_rate_weight * np.sum((actions - prev_actions) ** 2, axis=1),
    }
    cost = diag[:, D_NEXC] / (period * ns)
    return terms, cost


def total(terms: dict[str, np.ndarray]) -> np.ndarray:
    return terms["tracking"] + terms["normal_force"] + terms["action_rate"]
