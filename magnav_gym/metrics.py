"""The one metrics module: every evaluator, env and figure uses it. Fixed keys; arrays of shape (N,).

Computed from an episode's step log: one row of ``physics.plant.DIAG_FIELDS`` per control frame, whose
integrals are accumulated over the physics substeps (so metrics do not depend on the control rate):

    Er         = sqrt( (1/T) int_0^T (x* - x)^2 dt )      m      RMS tracking error
    ErMax      = max_t |x* - x|                           m      peak tracking error
    In         = int_0^T N(t)^2 dt                        N^2 s  normal-load index
    NMax       = max_t N(t)                               N      peak normal force
    N_rms      = sqrt(In / T)                             N      horizon-independent load (C3)
    NMax_late  = max_{t >= T_LATE} N(t)                   N      peak load the start pose does not pin
    T_over     = time with N > N_max                      s
    smoothness = (1/K) sum_k |a_k - a_{k-1}|^2            -      mean squared action change per frame
    T          = K * T_c                                  s      episode duration (K frames)

The integrals use the substep grid (right-rectangle rule), a refinement of the paper's 0.01 s log.

NMax_late is the peak over the frames that start at t >= T_LATE = 0.5 s (frame k covers (k T_c, (k+1) T_c]),
NaN for an episode shorter than that. NMax can be the load at t = 0, set by the start pose rather than by
the controller: the shipped learned controllers start with the magnet under the MO at 1.483 rad (0.675 uN)
and peak within their first 4 frames (mc, 5 trials of seed 8), then stay below it. 0.5 s (15 frames at 30 Hz) is clear of that
transient, so NMax_late ranks the load the controller itself causes (docs/model.md §1.14).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .params import UserInputError
from .physics.plant import D_E2_INT, D_E_ABS_MAX, D_N2_INT, D_N_MAX, D_N_OVER_TIME

KEYS = ("Er", "ErMax", "In", "NMax", "N_rms", "T_over", "smoothness", "T", "NMax_late")
UNITS = {"Er": "m", "ErMax": "m", "In": "N^2 s", "NMax": "N", "N_rms": "N", "T_over": "s",
         "smoothness": "-", "T": "s", "NMax_late": "N"}
# how reports show each metric: (factor from SI, unit shown)
DISPLAY = {"Er": (1e3, "mm"), "ErMax": (1e3, "mm"), "In": (1.0, "N^2 s"), "NMax": (1e6, "uN"),
           "N_rms": (1e6, "uN"), "T_over": (1.0, "s"), "smoothness": (1.0, "-"), "T": (1.0, "s"),
           "NMax_late": (1e6, "uN")}
T_LATE = 0.5  # s, start of NMax_late's window


def fmt(key: str, value) -> str:
    """A metric value (SI) as reports print it: In in scientific notation, the rest scaled to 3 decimals."""
    if value is None or not np.isfinite(value):
        return "n/a"
    f, _ = DISPLAY[key]
    return f"{value:.3e}" if key == "In" else f"{value * f:.3f}"

_E2, _EMAX, _N2, _NMAX, _NOVER, _DA2, _K, _NLATE, _KLATE = range(9)  # _KLATE: first frame of NMax_late


@nb.njit(cache=True)
def accumulate(acc, d, da2):
    """Fold one frame's step-log row ``d`` (and its squared action change) into an accumulator row."""
    acc[_E2] += d[D_E2_INT]
    if d[D_E_ABS_MAX] > acc[_EMAX]:
        acc[_EMAX] = d[D_E_ABS_MAX]
    acc[_N2] += d[D_N2_INT]
    if d[D_N_MAX] > acc[_NMAX]:
        acc[_NMAX] = d[D_N_MAX]
    acc[_NOVER] += d[D_N_OVER_TIME]
    acc[_DA2] += da2
    if acc[_K] >= acc[_KLATE] and d[D_N_MAX] > acc[_NLATE]:
        acc[_NLATE] = d[D_N_MAX]
    acc[_K] += 1.0


class MetricAccumulator:
    """Running reduction of step-log rows for N episodes at once (the env keeps one)."""

    def __init__(self, n: int, period: float):
        self.period = float(period)
        self.first_late = float(math.ceil(T_LATE / self.period - 1e-9))
        self.acc = np.zeros((n, 9))
        self.acc[:, _KLATE] = self.first_late

    def reset(self, idx) -> None:
        self.acc[idx] = 0.0
        self.acc[idx, _KLATE] = self.first_late

    def update(self, diag: np.ndarray, actions: np.ndarray | None = None,
               prev_actions: np.ndarray | None = None) -> None:
        da2 = np.zeros(len(diag)) if actions is None else np.sum((actions - prev_actions) ** 2, axis=1)
        for i in range(len(diag)):
            accumulate(self.acc[i], diag[i], da2[i])

    def result(self, idx=slice(None)) -> dict[str, np.ndarray]:
        a = self.acc[idx]
        k = a[:, _K]
        t = k * self.period
        with np.errstate(invalid="ignore", divide="ignore"):
            er = np.sqrt(a[:, _E2] / t)
            nrms = np.sqrt(a[:, _N2] / t)
            smooth = a[:, _DA2] / k
        late = np.where(k > a[:, _KLATE], a[:, _NLATE], np.nan)
        return {"Er": er, "ErMax": a[:, _EMAX].copy(), "In": a[:, _N2].copy(), "NMax": a[:, _NMAX].copy(),
                "N_rms": nrms, "T_over": a[:, _NOVER].copy(), "smoothness": smooth, "T": t, "NMax_late": late}


def compute(log: np.ndarray, period: float, actions: np.ndarray | None = None,
            initial_actions: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Metrics of N episodes from their step logs.

    Args:
        log: (K, N, len(DIAG_FIELDS)) or (K, len(DIAG_FIELDS)) for one episode of K frames.
        period: control period T_c (s).
        actions: optional (K, N, 2) actions, for ``smoothness`` (NaN without them).
        initial_actions: (N, 2) action before the first frame (zeros by default).
    Returns a dict with ``KEYS``, each an array of shape (N,).
    """
    lg = np.asarray(log, dtype=float)
    if lg.ndim == 2:
        lg = lg[:, None, :]
        if actions is not None:
            actions = np.asarray(actions, dtype=float)[:, None, :]
    if lg.ndim != 3 or lg.shape[0] == 0:
        raise UserInputError(f"log must have shape (K>0, N, D), got {np.shape(log)}")
    n = lg.shape[1]
    acc = MetricAccumulator(n, period)
    prev = np.zeros((n, 2)) if initial_actions is None else np.asarray(initial_actions, float)
    for k in range(lg.shape[0]):
        if actions is None:
            acc.update(lg[k])
        else:
            acc.update(lg[k], actions[k], prev)
            prev = actions[k]
    out = acc.result()
    if actions is None:
        out["smoothness"] = np.full(n, np.nan)
    return out
