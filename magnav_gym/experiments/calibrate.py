"""``magnav calibrate``: fit the plant's uncertain parameters to a recorded run.

The log (CSV, one row per camera frame, SI units; header line required, ``#`` lines are comments):

    t         s     frame time (uniform, 1 / camera_rate)
    x_cam     m     the camera's MO position as the controller saw it (with the rig's latency)
    x_m       m     magnet x from the encoder at that frame
    theta_m   rad   magnet tilt from the encoder at that frame
    x_m_cmd   m     the x setpoint sent after that frame (in force until the next frame)
    theta_cmd rad   the tilt setpoint sent after that frame
    x_ref     m     optional: the reference (not used by the fit)

The run is replayed open loop: the plant starts at rest at the first camera sample with the magnet at
the first encoder readings, and the recorded setpoints drive it frame by frame (``physics.plant_step``,
the same step as every env). A candidate parameter set predicts x_cam(k) = x(t_k - L T) (L =
``sensor.latency_frames``, the camera buffer's convention) and the encoder readings; the residuals are
their differences from the log, each divided by its noise level (``CalibrationSpec.noise``), so the
sum of squares is a chi-square when the noise levels are right.

The fit: differential evolution (``scipy.optimize.differential_evolution``, ``vectorized=True``) over
the continuous free parameters, a whole population replayed as one batch of plants; the integer
latency (if free) is profiled: every candidate is scored at its best latency. Then
``scipy.optimize.least_squares`` (trust-region reflective, within the bounds) refines up to
``polish_starts`` points (DE's best, the encoder-basin start below, the spec's start point, a
scrambled Sobol design), each at its best latency, with a forward-difference Jacobian replayed as one
batch (``SCREEN_NFEV`` evaluations from each, then to convergence from the ``FULL_POLISHES`` best end
points); the lowest chi-square wins and the other minima are reported. The drive's oscillatory
response makes chi-square multimodal in the coupling: with a single polish from DE's best, 2 of 12
synthetic logs ended 60 % off in a secondary basin, and with the multi-start polish 1 of 20 bootstrap
refits still did. The encoders see only the drive (the MO does not act on the magnet), so a second DE
over the parameters the encoder channels respond to, on those channels alone with the rest at DE's
best, gives one start in the drive basin the encoders pick, where the MO parameters need not
compensate a wrong drive. A derivative-free compass search (``_pattern_polish``) then continues from the
best end: chi2 is jagged where a candidate's contact regime switches at another substep (+-2 between
neighbouring drag coefficients on issue 25's log), and the forward-difference Jacobian can stop on a jag.

The verdict comes from the data's global behaviour, not from the Jacobian. Every continuous free parameter
is profiled: held at ``PROFILE_GRID`` values across its bounds and at values stepping geometrically away
from the fit, the others (and the MO's start) re-optimised at every point by a batched Levenberg-Marquardt
(``PROFILE_LM_ITERS`` iterations from the fit, or from the fit moved along the covariance's regression
line where that starts lower), each point at its best latency. The residuals of the profiles are over
max(stated noise level, the fit's residual RMS) per channel, so a log noisier than the spec says cannot
sharpen them. The 95 % interval is where the profile stays within ``PROFILE_DCHI2`` = 3.84 (chi2(1)'s 95 %
quantile, Wilks) of its minimum, the hull of every such point; the reported std is its width / 3.92. A
parameter whose profile does not rise on both sides within its bounds is **not identifiable** (no finite
std), whatever the Jacobian says: a side rises when the profile crosses 3.84 and reaches
``PROFILE_DECISIVE`` = 16 somewhere on that side (chi2 differences are not chi2(1)-distributed where regime
switches make the objective piecewise: a profile that plateaus at a few times 3.84 is not evidence), and
the interval must hold the fitted value. Otherwise its profile std relative to the value gives "yes"
(< ``IDENTIFIED_REL``) or "weakly" (< ``UNIDENTIFIED_REL``). A profile point below the fit by more than 3.84
means the fit missed the global minimum (a secondary basin): the fit is polished again from there once
and the verdict redone (``refit_from_profile`` in the report). The Jacobian's sandwich covariance
A+ B A+ (A = J^T J, B = J^T S J, S each channel's residual variance at the fit) is kept as the *local* std
(``local_std``), the correlations and the trade-offs (|correlation| > ``TRADE_OFF_CORR``); a parameter the
Jacobian does not see is also scanned across its bounds with the rest held (``range_scan``). The latency's
profile is the same rule on its integer range: the continuous parameters re-optimised at every latency,
identified when only one latency lies within 3.84 of the minimum and the profile rises on both sides (to
16; a best latency at the range's upper end is not identified; below a lower bound of 0 there is none). The
profiles cost about as many replays as the fit (measured on issue 25's log: 2 363 plants, 19 s, beside a
fit of 2 560).

``bootstrap: B`` (or ``--bootstrap B``) adds a parametric bootstrap: B synthetic logs (the fit's replay
plus fresh noise at each channel's residual RMS), each refitted from scratch through the execution layer
(``--backend ray`` fans them out); the verdict takes the larger uncertainty (and never makes a flat
profile identifiable).

Outputs (``--out``): ``calibration.json`` (values, profile intervals and standard deviations, local
standard deviations, correlations, the profiles, identifiability, optimiser records), ``report.md``,
``residuals.csv``, ``fit.png`` (measured against simulated), ``profiles.png`` (every profile) and
``calibrated.yaml``, the base env config with the fitted values, which ``gym.make("MagNav-v0", config=...)``
and every command accept. ``magnav calibrate --example`` writes a
synthetic log of this simulator with hidden parameters beside it (``make_example_log``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import ConfigError, load_yaml, make_config, to_dict
from ..params import ParameterError, PlantParams, UserInputError
from .execution import LocalBackend, ordered_map, progress_bar

LOG_COLUMNS = ("t", "x_cam", "x_m", "theta_m", "x_m_cmd", "theta_cmd")
OPTIONAL_COLUMNS = ("x_ref",)
IDENTIFIED_REL, UNIDENTIFIED_REL = 0.1, 0.5  # relative std: below the first 'yes', below the second 'weakly'
TRADE_OFF_CORR = 0.95
SCREEN_NFEV = 10  # least-squares evaluations from each start before the best ends are polished in full
FULL_POLISHES = 2
# the screening polish stops when chi2 changes by less than 1e-5 of itself (~0.01 at chi2 ~ 600, far below
# the change of 1 that one standard deviation makes); the full polish goes to 1e-10, because a parameter
# fitted to noise-free channels (the drive coupling to the encoders) is otherwise left off by more than its
# std (measured: 0.16 % off against a 0.02 % std at 1e-5)
SCREEN_TOL, FULL_TOL = 1e-5, 1e-10
FULL_NFEV = 200  # a full polish that has not converged by then stops (chi2 decides between the ends)
RANGE_SCAN = 17  # grid points of the scan of a parameter the Jacobian does not see
LOST_PENALTY = 1e6  # added to a target fit's chi2 when a candidate loses an MO in any trial


# ----------------------------------------------------------------------------------------------- the log
@dataclass(frozen=True)
class RunLog:
    t: np.ndarray
    x_cam: np.ndarray
    x_m: np.ndarray
    theta_m: np.ndarray
    cmd: np.ndarray  # (K, 2)
    x_ref: np.ndarray | None = None

    @property
    def frames(self) -> int:
        return len(self.t)


# ~230 k rows of full-precision numbers (~2 h at 30 Hz): a log is parsed whole and replayed whole by every
# candidate plant of a DE generation, so its size bounds what the fit allocates
MAX_LOG_BYTES = 32 * 2**20


def read_log(path: str | Path) -> RunLog:
    """A log in the format of the module docstring, checked (size, UTF-8 text, columns, finite values,
    uniform time)."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"log {str(p)!r} not found")
    from ..fileio import read_text_file

    text = read_text_file(p, MAX_LOG_BYTES,
                          too_big="a log may have (about 2 h at 30 Hz); calibrate on a shorter section of the run",
                          not_text="the log is a CSV text file (the format of `magnav calibrate --example`); save it "
                                   "as UTF-8 CSV")
    if "\x00" in text:
        raise UserInputError(f"{p}: holds NUL bytes, so it is a binary file, not a CSV log; pass the CSV file "
                             "(the format of `magnav calibrate --example`)")
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    if len(lines) < 3:
        raise UserInputError(f"{p}: a header and at least two rows needed")
    head = [h.strip() for h in lines[0].split(",")]
    missing = [c for c in LOG_COLUMNS if c not in head]
    unknown = [c for c in head if c not in LOG_COLUMNS + OPTIONAL_COLUMNS]
    if missing or unknown:
        raise UserInputError(f"{p}: columns {head}: missing {missing}, unknown {unknown}; the log needs "
                             f"{list(LOG_COLUMNS)} (optional {list(OPTIONAL_COLUMNS)}), SI units")
    try:
        data = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    except ValueError as exc:
        raise UserInputError(f"{p}: not numeric ({exc})") from None
    if data.ndim != 2 or data.shape[1] != len(head):
        raise UserInputError(f"{p}: every row needs {len(head)} values")
    if not np.all(np.isfinite(data)):
        row = int(np.argwhere(~np.isfinite(data))[0, 0])
        raise UserInputError(f"{p}: row {row + 1} has a non-finite value")
    col = {h: data[:, i] for i, h in enumerate(head)}
    dt = np.diff(col["t"])
    if not (np.all(dt > 0) and np.ptp(dt) <= 1e-6 * max(1.0, dt.mean()) + 1e-9):
        raise UserInputError(f"{p}: t must increase by one camera period per row (got steps {dt.min():.6g}.."
                             f"{dt.max():.6g} s)")
    return RunLog(col["t"], col["x_cam"], col["x_m"], col["theta_m"],
                  np.stack([col["x_m_cmd"], col["theta_cmd"]], axis=1), col.get("x_ref"))


def write_log(path: str | Path, log: RunLog, comment: str = "") -> Path:
    from ..fileio import atomic_write_text

    cols = list(LOG_COLUMNS) + (["x_ref"] if log.x_ref is not None else [])
    arr = [log.t, log.x_cam, log.x_m, log.theta_m, log.cmd[:, 0], log.cmd[:, 1]] + \
        ([log.x_ref] if log.x_ref is not None else [])
    body = "\n".join(",".join(repr(float(v)) for v in row) for row in np.stack(arr, axis=1))
    head = "".join(f"# {ln}\n" for ln in comment.splitlines())
    return atomic_write_text(Path(path), head + ",".join(cols) + "\n" + body + "\n")


# ----------------------------------------------------------------------------------------------- the spec
@dataclass(frozen=True)
class FreeParam:
    param: str  # a dotted PlantParams field (or drive.coupling, a factor)
    lower: float
    upper: float
    start: float | None = None  # optional: a point for the optimiser's first population
    log_scale: bool = False  # search log10 of the value (for parameters spanning decades, e.g. a bandwidth)

    @property
    def integer(self) -> bool:
        return self.param == "sensor.latency_frames"


@dataclass(frozen=True)
class CalibrationSpec:
    base: str  # env config (file or preset name) whose plant is calibrated; the fitted values go on it
    log: str | None  # the recorded run (relative paths: to the spec file) ...
    free: tuple[FreeParam, ...]
    targets: str | None = None  # ... or a target-metrics file (``fit_metrics``); exactly one of the two
    noise: dict = field(default_factory=dict)  # x_cam / x_m / theta_m noise levels (default: base sensor, 1e-5 m, 1e-3 rad)
    popsize: int = 12
    maxiter: int = 40
    seed: int = 0
    polish_starts: int = 8  # least-squares starts after DE (see calibrate)
    bootstrap: int = 0  # parametric-bootstrap replicates (0: the Jacobian's uncertainty only)
    path: Path | None = None
    use_settings: tuple[str, ...] | None = None  # target fits: only these settings of the targets file


SPEC_KEYS = {"base", "log", "targets", "free", "noise", "popsize", "maxiter", "seed", "polish_starts", "bootstrap",
             "use_settings"}
# A free parameter ``controller.<scripted name>.<gain>`` is a gain of that controller (its gains file,
# configs/controllers/), fitted closed loop with the plant's parameters in a target-metric fit; the gains that
# take one value per env, so every candidate of a DE population runs in one batch (controllers/gains.py).
# n_star too: mode 3 starts each env of a batch at its own N*'s lowest-load pose (the reset options take one
# value per env; until 2026-12-22 every env started at the batch's smallest N*'s pose, so a candidate's result
# depended on the others': mode3-paper Er 22.7 mm in a DE batch, 5.5 alone).
CONTROLLER_PREFIX = "controller."
BATCHED_GAINS = ("k_p", "k_i", "k_d", "k_f", "n_star")


def example_spec() -> Path:
    """The shipped example spec (``configs/calibration/example.yaml``, fitting ``example_log.csv``)."""
    from .benchmark import config_root

    return config_root() / "calibration" / "example.yaml"


def find_spec(name: str | Path) -> Path:
    """A spec path as given, else relative to the shipped configs (``calibration/example.yaml``)."""
    from .benchmark import config_root

    p = Path(name)
    if p.is_file():
        return p
    for cand in (config_root() / p, config_root() / "calibration" / p):
        if cand.is_file():
            return cand
    raise FileNotFoundError(f"calibration spec {str(p)!r} not found (the shipped example: {example_spec()})")


# What a spec may ask the fit to do: a DE population is popsize x (free parameters) replays of the whole log
# per generation, and each bootstrap replicate or polish start is a fit of its own (the example's fit: ~1 min).
SPEC_INT_MAX = {"popsize": 1000, "maxiter": 10_000, "polish_starts": 1000, "bootstrap": 1000}
SPEC_INT_WHY = {"popsize": "the DE replays popsize x free parameters plants per generation",
                "bootstrap": "each replicate is a full refit; 20-200 give a 95 % interval"}


def load_spec(path: str | Path) -> CalibrationSpec:
    """A calibration spec (YAML), strictly checked: unknown keys, bounds and parameter names."""
    p = Path(path)
    raw = load_yaml(p)
    unknown = set(raw) - SPEC_KEYS
    if unknown:
        raise ConfigError(f"{p}: unknown key(s) {sorted(unknown)}; valid: {sorted(SPEC_KEYS)}")
    for k in ("base", "free"):
        if k not in raw:
            raise ConfigError(f"{p}: '{k}' is required")
    if ("log" in raw) == ("targets" in raw):
        raise ConfigError(f"{p}: give exactly one of 'log' (a recorded run) and 'targets' (target metrics)")
    free = []
    if not isinstance(raw["free"] or [], list):
        raise ConfigError(f"{p}: free = {raw['free']!r}: a list of {{param, lower, upper}} mappings")
    for i, f in enumerate(raw["free"] or []):
        if not isinstance(f, dict) or set(f) - {"param", "lower", "upper", "start", "log_scale"} or \
                not {"param", "lower", "upper"} <= set(f):
            raise ConfigError(f"{p}: free[{i}] = {f!r}: a mapping with param, lower, upper (optional start, "
                              "log_scale)")
        for k in ("lower", "upper", "start"):
            v = f.get(k)
            if (v is not None or k != "start") and (isinstance(v, bool) or not isinstance(v, (int, float))):
                raise ConfigError(f"{p}: free[{i}].{k} = {v!r}: a number (in the parameter's SI unit)")
        fp = FreeParam(str(f["param"]), float(f["lower"]), float(f["upper"]),
                       None if f.get("start") is None else float(f["start"]), bool(f.get("log_scale", False)))
        if fp.log_scale and not fp.lower > 0:
            raise ConfigError(f"{p}: free[{i}] {fp.param}: log_scale needs lower > 0")
        if not (math.isfinite(fp.lower) and math.isfinite(fp.upper) and fp.lower < fp.upper):
            raise ConfigError(f"{p}: free[{i}] {fp.param}: need finite lower < upper")
        if fp.start is not None and not fp.lower <= fp.start <= fp.upper:
            raise ConfigError(f"{p}: free[{i}] {fp.param}: start {fp.start} outside [{fp.lower}, {fp.upper}]")
        free.append(fp)
    if not free:
        raise ConfigError(f"{p}: no free parameters")
    if len({f.param for f in free}) != len(free):
        raise ConfigError(f"{p}: a parameter is listed twice in free")
    noise = raw.get("noise") or {}
    if not isinstance(noise, dict):
        raise ConfigError(f"{p}: noise = {noise!r}: a mapping of levels for x_cam (m), x_m (m), theta_m (rad)")
    noise = dict(noise)
    bad = set(noise) - {"x_cam", "x_m", "theta_m"}
    # a level divides the residuals: 0 or inf would give the fit an infinite or a zero objective
    if bad or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0
                      for v in noise.values()):
        raise ConfigError(f"{p}: noise: finite positive levels for x_cam (m), x_m (m), theta_m (rad); got {noise}")
    ints = {}
    for k, lo in (("popsize", 4), ("maxiter", 1), ("seed", 0), ("polish_starts", 1), ("bootstrap", 0)):
        v = raw.get(k, getattr(CalibrationSpec, k))
        if not isinstance(v, int) or isinstance(v, bool) or v < lo:
            raise ConfigError(f"{p}: {k} = {v!r}: an integer >= {lo}")
        if v > SPEC_INT_MAX.get(k, v):
            raise ConfigError(f"{p}: {k} = {v!r}: at most {SPEC_INT_MAX[k]}"
                              + (f" ({SPEC_INT_WHY[k]})" if k in SPEC_INT_WHY else ""))
        ints[k] = v
    if ints["bootstrap"] == 1:
        raise ConfigError(f"{p}: bootstrap = 1: 0 (no bootstrap) or at least 2 replicates (20 or more for a 95 % "
                          "interval worth reading)")
    use = raw.get("use_settings")
    if use is not None and (raw.get("targets") is None or not isinstance(use, list) or not use
                            or not all(isinstance(u, str) for u in use)):
        raise ConfigError(f"{p}: use_settings = {use!r}: a non-empty list of setting names of the targets file "
                          "(only with targets)")
    if raw.get("log") is not None and any(f.param.startswith(CONTROLLER_PREFIX) for f in free):
        raise ConfigError(f"{p}: controller.* parameters are fitted closed loop: they need 'targets' (a log is "
                          "replayed open loop, with its recorded setpoints)")
    spec = CalibrationSpec(str(raw["base"]), None if raw.get("log") is None else str(raw["log"]), tuple(free),
                           None if raw.get("targets") is None else str(raw["targets"]), noise, path=p,
                           use_settings=None if use is None else tuple(use), **ints)
    base_plant(spec)  # checks the parameter names and that the bounds make valid plants
    return spec


def _continuous(spec: CalibrationSpec) -> list[FreeParam]:
    """The continuous free parameters, in the spec's order (the order of every fitted vector)."""
    return [f for f in spec.free if not f.integer]


def _resolve(spec: CalibrationSpec, rel: str) -> Path:
    q = Path(rel)
    return q if q.is_absolute() or spec.path is None else (spec.path.parent / q)


def base_config(spec: CalibrationSpec):
    from .benchmark import config_root

    cand = _resolve(spec, spec.base)
    if not cand.is_file() and (config_root() / spec.base).is_file():
        cand = config_root() / spec.base
    return make_config(cand if cand.is_file() else None, scenario_name=None if cand.is_file() else spec.base)


def base_plant(spec: CalibrationSpec) -> PlantParams:
    from ..scenarios import VIRTUAL_PARAMS, apply_perturbation, base_value

    plant = base_config(spec).plant
    for f in spec.free:
        if f.param.startswith(CONTROLLER_PREFIX):
            _check_controller_param(f)
            continue
        if f.param not in VIRTUAL_PARAMS:
            try:
                base_value(plant, f.param)
            except (KeyError, AttributeError, ParameterError):
                raise ConfigError(f"free parameter {f.param!r} is not a plant field (e.g. contact.dynamic_friction, "
                                  "sensor.latency_frames, drive.coupling)") from None
        for v in (f.lower, f.upper):
            try:
                apply_perturbation(plant, {f.param: int(round(v)) if f.integer else v})
            except ParameterError as exc:
                raise ConfigError(f"free parameter {f.param}: bound {v:g} is not a valid plant ({exc})") from None
    return plant


def controller_param(name: str) -> tuple[str, str] | None:
    """``controller.<scripted name>.<gain>`` -> (name, gain); None for a plant parameter."""
    if not name.startswith(CONTROLLER_PREFIX):
        return None
    preset, _, gain = name[len(CONTROLLER_PREFIX):].rpartition(".")
    return preset, gain


def _check_controller_param(f: FreeParam) -> None:
    from ..controllers.gains import PRESETS, load_preset, with_overrides

    preset, gain = controller_param(f.param)
    if preset not in PRESETS:
        raise ConfigError(f"free parameter {f.param!r}: {preset!r} is not a scripted controller ({sorted(PRESETS)}); "
                          "write controller.<name>.<gain>, e.g. controller.mode3-paper.k_p")
    names = [x.name for x in dataclasses.fields(load_preset(preset))]
    if gain not in names or gain not in BATCHED_GAINS:
        raise ConfigError(f"free parameter {f.param!r}: {preset} has no fittable gain {gain!r}; the fittable "
                          f"gains are {[g for g in BATCHED_GAINS if g in names]}")
    for v in (f.lower, f.upper):
        try:
            with_overrides(load_preset(preset), {gain: v}, preset)
        except (ParameterError, UserInputError) as exc:
            raise ConfigError(f"free parameter {f.param}: bound {v:g} is not a valid gain ({exc})") from None


def _split_candidate(cand: dict, mode: str) -> tuple[dict, dict]:
    """A candidate's plant values, and the gains of ``mode`` among its controller values."""
    plant, gains = {}, {}
    for k, v in cand.items():
        cp = controller_param(k)
        if cp is None:
            plant[k] = v
        elif cp[0] == mode:
            gains[cp[1]] = v
    return plant, gains


# ----------------------------------------------------------------------------------------------- replay
def _plants(base: PlantParams, names: list[str], values: np.ndarray) -> list[PlantParams]:
    from ..scenarios import apply_perturbation

    return [apply_perturbation(base, dict(zip(names, map(float, row)))) for row in np.atleast_2d(values)]


X0 = "initial.x0"  # a nuisance parameter: the MO's true start position (the log has only a noisy camera sample)


def replay(base: PlantParams, names: list[str], values: np.ndarray, log: RunLog) -> dict[str, np.ndarray]:
    """Open-loop replay of the log's setpoints for every row of ``values`` (one plant each, one batch):
    the MO position x (P, K) and the encoder readings x_m, theta_m (P, K) at the log's frames. A column
    named ``initial.x0`` is the MO's start position (default: the first camera sample)."""
    from ..physics import plant as P

    values = np.atleast_2d(values)
    x0 = np.full(len(values), float(log.x_cam[0]))
    if X0 in names:
        j = names.index(X0)
        x0 = values[:, j]
        names = names[:j] + names[j + 1:]
        values = np.delete(values, j, axis=1)
    plist = _plants(base, names, values)
    n, k = len(plist), log.frames
    packed = P.pack_batch(plist)
    state = P.initial_state(plist[0], n, x_m0=float(log.x_m[0]), theta0=float(log.theta_m[0]))
    state[:, P.S_X] = x0
    ref = P.reference_array(n)
    out = {key: np.empty((n, k)) for key in ("x", "x_m", "theta_m")}
    out["x"][:, 0], out["x_m"][:, 0], out["theta_m"][:, 0] = state[:, P.S_X], state[:, P.S_X_M], state[:, P.S_THETA_M]
    cmd = np.empty((n, 2))
    for j in range(k - 1):
        cmd[:] = log.cmd[j]
        state, _ = P.plant_step(state, cmd, packed, ref, plant_params=plist[0])
        out["x"][:, j + 1], out["x_m"][:, j + 1], out["theta_m"][:, j + 1] = \
            state[:, P.S_X], state[:, P.S_X_M], state[:, P.S_THETA_M]
    return out


def _noise(spec: CalibrationSpec, base: PlantParams) -> np.ndarray:
    nz = {"x_cam": base.sensor.position_noise or 5e-5, "x_m": 1e-5, "theta_m": 1e-3} | dict(spec.noise)
    return np.array([nz["x_cam"], nz["x_m"], nz["theta_m"]])


def residuals(sim: dict, log: RunLog, latency: int, sigma: np.ndarray) -> np.ndarray:
    """(P, 3K) residuals, each over its noise level: camera (at the latency), x encoder, tilt encoder."""
    idx = np.maximum(np.arange(log.frames) - int(latency), 0)
    return np.concatenate([(sim["x"][:, idx] - log.x_cam) / sigma[0], (sim["x_m"] - log.x_m) / sigma[1],
                           (sim["theta_m"] - log.theta_m) / sigma[2]], axis=1)


# ----------------------------------------------------------------------------------------------- the fit
def _fit_log(spec: CalibrationSpec, base: PlantParams, log: RunLog, sigma: np.ndarray, progress: bool = False):
    """The log fit itself (DE, then the multi-start polish): a namespace of the fit and its helpers."""
    from types import SimpleNamespace

    from scipy.optimize import least_squares

    lat_free = [f for f in spec.free if f.integer]
    # the MO's start position is fitted too, within 5 camera sigmas of the first sample
    x0_free = FreeParam(X0, float(log.x_cam[0] - 5 * sigma[0]), float(log.x_cam[0] + 5 * sigma[0]),
                        float(log.x_cam[0]))
    cont = _continuous(spec) + [x0_free]
    names = [f.param for f in cont]
    lat_range = (range(int(round(lat_free[0].lower)), int(round(lat_free[0].upper)) + 1) if lat_free
                 else [base.sensor.latency_frames])
    lo, hi = np.array([f.lower for f in cont]), np.array([f.upper for f in cont])
    evals = {"replayed_plants": 0}

    def sim_of(x):  # x: (n_cont,) or (P, n_cont) in physical units
        x = np.atleast_2d(x)
        evals["replayed_plants"] += len(x)
        return replay(base, names, x, log)

    def chi2_all_lat(sim):
        return np.stack([np.sum(residuals(sim, log, L, sigma) ** 2, axis=1) for L in lat_range], axis=1)

    bar = progress_bar(spec.maxiter, "calibrate (DE generations)", progress)

    def de_objective(x_cols):  # vectorized: (n_cont, S) -> (S,)
        return chi2_all_lat(sim_of(x_cols.T)).min(axis=1)

    starts = [f.start for f in cont]
    de = _de(spec, de_objective, lo, hi, 1e-8, x0=np.array(starts) if all(s is not None for s in starts) else None,
             callback=_ticker(bar))
    if bar is not None:
        bar.close()
    scale = hi - lo

    def resid_at(latency):
        return lambda x: residuals(sim_of(x), log, latency, sigma)[0]

    def jac_at(latency):
        def jac(x):
            steps = np.where(x + 1e-4 * scale <= hi, 1e-4 * scale, -1e-4 * scale)
            r = residuals(sim_of(np.vstack([x, x + np.diag(steps)])), log, latency, sigma)
            return ((r[1:] - r[0]) / steps[:, None]).T
        return jac

    # The least-squares polish runs from several starts (DE's best, the spec's start point, a Sobol
    # design over the bounds): the drive's response makes chi2 multimodal in the coupling, and DE's
    # best can sit in a secondary basin. The lowest chi2 wins; the other minima are reported.
    def polish(x, max_nfev, tol):
        lat, ls = None, None
        for _ in range(3):  # at the point's best latency, again if the polish moved it
            best = list(lat_range)[int(np.argmin(chi2_all_lat(sim_of(x))[0]))]
            if best == lat:
                break
            lat = best
            ls = least_squares(resid_at(lat), x, jac=jac_at(lat), bounds=(lo, hi), x_scale=scale, method="trf",
                               xtol=tol, ftol=tol, max_nfev=max_nfev)
            x = ls.x
        return {"chi2": float(np.sum(resid_at(lat)(x) ** 2)), "ls": ls, "latency": lat,
                "profile": chi2_all_lat(sim_of(x))[0]}

    # The encoders see only the magnet's drive (the MO does not act on it), and chi2 is multimodal in the
    # drive's parameters: the joint DE can converge to a secondary drive basin whose MO parameters
    # compensate on the camera (1 of 20 bootstrap refits of the shipped example ended at coupling 1.364
    # against 0.85, chi2 690 against 667 in the true basin). A second DE, over only the parameters the
    # encoders respond to and on the encoder channels alone, gives the polish a start in the basin the
    # encoders pick (DE's best elsewhere).
    x_de = np.asarray(de.x, dtype=float)
    steps = np.where(x_de + 0.01 * scale <= hi, 0.01 * scale, -0.01 * scale)
    enc = residuals(sim_of(np.vstack([x_de, x_de + np.diag(steps)])), log, lat_range[0], sigma)[:, log.frames:]
    drive = np.flatnonzero(np.any(enc[1:] != enc[0], axis=1))
    extra, encoder_start = [], None
    if 0 < drive.size < len(cont):
        def encoder_objective(cols):  # vectorized: (n_drive, S) -> (S,), the other parameters at DE's best
            pts = np.repeat(x_de[None], cols.shape[1], axis=0)
            pts[:, drive] = cols.T
            return np.sum(residuals(sim_of(pts), log, lat_range[0], sigma)[:, log.frames:] ** 2, axis=1)

        sub = _de(spec, encoder_objective, lo[drive], hi[drive], 1e-8)
        x_enc = x_de.copy()
        x_enc[drive] = sub.x
        extra.append(x_enc)
        encoder_start = {names[i]: float(v) for i, v in zip(drive, sub.x)}

    # a short polish from every start, then a full one from the best ends
    screened = sorted((polish(x, SCREEN_NFEV, SCREEN_TOL) for x in _polish_starts(
        de, lo, hi, starts, spec.polish_starts, spec.seed, extra)), key=lambda d: d["chi2"])
    polished = [polish(d["ls"].x, FULL_NFEV, FULL_TOL) for d in screened[:FULL_POLISHES]] + screened[FULL_POLISHES:]
    polished.sort(key=lambda d: d["chi2"])
    ls, latency, profile = polished[0]["ls"], polished[0]["latency"], polished[0]["profile"]
    # Chi2 is jagged where a candidate's contact regime switches at another substep (measured: +-2 between
    # neighbouring drag coefficients on issue 25's log), and the forward-difference Jacobian of least squares
    # can stop on such a jag. A derivative-free compass search from its end (steps from 1 % of the bounds
    # down, 2 n plants per step in one batch) moves on where any coordinate step lowers chi2.
    before = evals["replayed_plants"]
    x_fit, chi_dfp = _pattern_polish(lambda pts: np.sum(residuals(sim_of(pts), log, latency, sigma) ** 2, axis=1),
                                     np.asarray(ls.x, dtype=float), lo, hi)
    pattern = {"chi2_before": polished[0]["chi2"], "chi2_after": float(chi_dfp),
               "plants": evals["replayed_plants"] - before}
    profile = chi2_all_lat(sim_of(x_fit))[0]
    resid = resid_at(latency)
    jac = jac_at(latency)(x_fit)  # at the end point (the covariance's Jacobian)

    def refit(x):
        """Polish again from ``x`` (least squares to convergence at its best latency, then the compass search):
        (x, latency, Jacobian, chi2 per latency at x)."""
        d = polish(np.asarray(x, dtype=float), FULL_NFEV, FULL_TOL)
        lat = d["latency"]
        xp, _ = _pattern_polish(lambda pts: np.sum(residuals(sim_of(pts), log, lat, sigma) ** 2, axis=1),
                                np.asarray(d["ls"].x, dtype=float), lo, hi)
        return xp, lat, jac_at(lat)(xp), chi2_all_lat(sim_of(xp))[0], resid_at(lat)

    return SimpleNamespace(refit=refit, cont=cont, names=names, lo=lo, hi=hi, scale=scale, lat_range=lat_range,
                           lat_free=lat_free,
                           de=de, polished=polished, ls=ls, latency=latency, profile=profile, x_fit=x_fit,
                           resid=resid, sim_of=sim_of, evals=evals, encoder_start=encoder_start, jac=jac,
                           pattern=pattern)


PATTERN_START, PATTERN_MIN, PATTERN_ITERS = 1e-2, 1e-7, 40  # compass steps (fractions of the bounds), iterations


def _pattern_polish(chi_fun, x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, float]:
    """Derivative-free polish: a compass search (every coordinate +- its step, all 2 n points in one batch
    of ``chi_fun`` (P, n) -> (P,)); the best point that lowers chi2 is taken, else every step halves, until the
    steps fall below ``PATTERN_MIN`` of the bounds or ``PATTERN_ITERS`` batches. Never raises chi2."""
    x = np.array(x, dtype=float)
    scale = hi - lo
    step = PATTERN_START * scale
    c = float(chi_fun(x[None])[0])
    eye = np.eye(len(x))
    for _ in range(PATTERN_ITERS):
        if np.all(step < PATTERN_MIN * scale):
            break
        pts = np.clip(np.concatenate([x + eye * step, x - eye * step]), lo, hi)
        cc = chi_fun(pts)
        k = int(np.argmin(cc))
        if cc[k] < c:
            x, c = pts[k].copy(), float(cc[k])
        else:
            step = step * 0.5
    return x, c


# ----------------------------------------------------------------------------------------------- profiles
# The identifiability verdict comes from chi2 profiles, not from the Jacobian: the Jacobian's curvature at the
# fit is local, and where chi2 is flat and jagged in a parameter (a contact-regime switch moving by a substep)
# it claims a precision the data does not have (issue 25: a drag coefficient 37 % off reported at 0.11 %).
# The profile of parameter p is chi2 minimised over the others with p held at each of a set of values across
# its bounds; the 95 % interval is where it stays below its minimum + PROFILE_DCHI2 (Wilks: 2 log L ratio is
# chi2(1)-distributed, 95 % quantile 3.84; the same level as the bootstrap's 95 % interval). A parameter whose
# profile does not rise by PROFILE_DCHI2 on both sides within its bounds is not identifiable.
PROFILE_DCHI2 = 3.84
PROFILE_GRID = 9  # uniform points across the bounds (both bounds included): where else the data might sit
PROFILE_RATIO = 3.0  # near the fit the points step away geometrically (the interval edges are interpolated),
PROFILE_NEAR = 7  # at most this many on each side
PROFILE_CHUNK = 48  # plants per replay batch in the profiles (below the plant's threaded path: on a shared
# 2-core machine the threaded kernel ran 3-10x slower per plant than the serial one; measured 2026-12-22)
PROFILE_LM_ITERS = 4  # batched Levenberg-Marquardt iterations re-optimising the others at each point
PROFILE_FD = 1e-3  # its forward-difference step, a fraction of each bound range (wider than a regime jag)
# A side of a profile counts as rising only if it also reaches PROFILE_DECISIVE (4 standard deviations of a
# parabola) somewhere within the bounds: chi2 differences here are not chi2(1)-distributed everywhere (regime
# switches make the objective piecewise; measured on a drawn set, bench under mode 2: the hidden values 17.6
# above the fit with 5 free parameters, and k_r0's profile rising past 3.84 to a plateau of 11.6 that holds
# the hidden value, -11 %, where the 3.84 interval alone claimed 0.9 %).
PROFILE_DECISIVE = 16.0
Z95 = 1.959964  # a normal's 95 % half-width in standard deviations: the profile std is the interval / (2 Z95)


def _lm_batch(rfun, X: np.ndarray, free, lo: np.ndarray, hi: np.ndarray, iters: int = PROFILE_LM_ITERS):
    """Levenberg-Marquardt on every row of ``X`` at once over the coordinates ``free`` (the others held),
    within the bounds. ``rfun``: (P, n) -> (P, m) residuals. Each iteration is one batch of forward
    differences (len(free) points per row) and one of the damped steps (a row moves only where chi2 falls, and
    its damping then drops 0.3x, else rises 30x), so the result never exceeds the start. Returns (X, chi2 per row)."""
    X = np.array(X, dtype=float)
    free = np.asarray(free, dtype=int)
    r = rfun(X)
    c = np.sum(r ** 2, axis=1)
    P, nf = len(X), free.size
    if nf == 0 or iters <= 0:
        return X, c
    rows = np.arange(P)
    h = PROFILE_FD * (hi - lo)[free]
    lam = np.full(P, 1e-3)
    for _ in range(iters):
        st = np.where(X[:, free] + h <= hi[free], h, -h)  # (P, nf), inward at the upper bound
        pts = np.repeat(X, nf, axis=0)
        pts[np.arange(P * nf), np.tile(free, P)] += st.ravel()
        J = (rfun(pts).reshape(P, nf, -1) - r[:, None, :]) / st[:, :, None]  # (P, nf, m)
        A = np.einsum("pim,pjm->pij", J, J)
        g = np.einsum("pim,pm->pi", J, r)
        d = np.diagonal(A, axis1=1, axis2=2)
        d = np.maximum(d, 1e-12 * d.max(axis=1, keepdims=True) + 1e-300)  # a direction chi2 does not see
        M = A + lam[:, None, None] * (d[:, :, None] * np.eye(nf))
        Xt = X.copy()
        Xt[:, free] = np.clip(X[:, free] - np.linalg.solve(M, g[:, :, None])[:, :, 0], lo[free], hi[free])
        rt = rfun(Xt)
        ct = np.sum(rt ** 2, axis=1)
        ok = ct < c
        X[ok], r[ok], c[ok] = Xt[ok], rt[ok], ct[ok]
        lam = np.where(ok, lam * 0.3, lam * 30.0)
    return X, c


def profile_points(value: float, lower: float, upper: float, near_step: float) -> np.ndarray:
    """The values a profile visits: PROFILE_GRID across the bounds and, from the fit outwards, value +-
    near_step * PROFILE_RATIO^k up to the bounds (the fit itself excluded: its chi2 is known)."""
    pts = list(np.linspace(lower, upper, PROFILE_GRID))
    for sgn in (1.0, -1.0):
        s = near_step
        for _ in range(PROFILE_NEAR):
            v = value + sgn * s
            if not lower < v < upper:
                break
            pts.append(v)
            s *= PROFILE_RATIO
    pts = np.unique(np.array(pts))
    return pts[np.abs(pts - value) > 1e-9 * (upper - lower)]


def profile_parameter(rfun, x_fit: np.ndarray, chi_fit: float, lo: np.ndarray, hi: np.ndarray, i: int,
                      near_step: float, slope: np.ndarray | None = None) -> dict:
    """Chi2 profile of coordinate ``i``: at every value of ``profile_points`` the other coordinates are
    re-optimised (``_lm_batch`` from the better of two starts: the fit's values, and the fit moved along the
    covariance's regression line ``slope`` (d x_j / d x_i), which follows a linear valley of correlated
    parameters). ``rfun``: (P, n) -> (P, m) residuals. Returns the values and chi2 (the fit's point
    included), sorted by value."""
    t = profile_points(float(x_fit[i]), float(lo[i]), float(hi[i]), near_step)
    X = np.repeat(np.asarray(x_fit, dtype=float)[None], len(t), axis=0)
    X[:, i] = t
    if slope is not None and np.all(np.isfinite(slope)):
        Xb = np.clip(X + np.outer(t - x_fit[i], slope), lo, hi)
        Xb[:, i] = t
        both = np.sum(rfun(np.concatenate([X, Xb])) ** 2, axis=1)
        X = np.where((both[len(t):] < both[:len(t)])[:, None], Xb, X)
    free = [j for j in range(len(x_fit)) if j != i]
    X, c = _lm_batch(rfun, X, free, lo, hi)
    vals = np.append(t, x_fit[i])
    chi = np.append(c, chi_fit)
    order = np.argsort(vals)
    return {"values": vals[order], "chi2": chi[order], "others": np.vstack([X, x_fit[None]])[order]}


def profile_summary(values, chi2, value: float, threshold: float = PROFILE_DCHI2,
                    decisive: float = PROFILE_DECISIVE) -> dict:
    """What a profile says: the interval where chi2 stays within ``threshold`` of its minimum (the hull of every
    point below it, each edge interpolated to the crossing), whether the profile rises on each side within the
    bounds (the outermost values are the bounds): past the threshold and, somewhere on that side, to
    ``decisive``; and the std the interval implies (its width / (2 x 1.96)); a profile that does not rise on
    both sides gives no finite std."""
    v, c = np.asarray(values, dtype=float), np.asarray(chi2, dtype=float)
    d = c - np.min(c)
    below = np.flatnonzero(d < threshold)
    a, b = int(below[0]), int(below[-1])

    def cross(j_in, j_out):  # the threshold crossing between a point in and one out, interpolated linearly in
        # sqrt(dchi2) (exact for a parabola; linear in dchi2 would put it ~13 % too close on a parabola)
        q_in, q_out = math.sqrt(max(d[j_in], 0.0)), math.sqrt(d[j_out])
        return float(v[j_in] + (math.sqrt(threshold) - q_in) / (q_out - q_in) * (v[j_out] - v[j_in]))

    rises_lower = a > 0 and float(d[:a].max()) >= max(decisive, threshold)
    rises_upper = b < len(v) - 1 and float(d[b + 1:].max()) >= max(decisive, threshold)
    lo_edge = cross(a, a - 1) if rises_lower else float(v[0])
    hi_edge = cross(b, b + 1) if rises_upper else float(v[-1])
    both = rises_lower and rises_upper
    std = (hi_edge - lo_edge) / (2 * Z95) if both else math.inf
    return {"interval": [lo_edge, hi_edge], "rises_lower": bool(rises_lower), "rises_upper": bool(rises_upper),
            "std": float(std), "max_rise": float(d.max()), "min_chi2": float(np.min(c)),
            "best_value": float(v[int(np.argmin(c))]),
            "contains_fit": bool(lo_edge <= value <= hi_edge)}


def profile_verdict(summary: dict, value: float) -> str:
    """'no' unless the profile rises past the threshold on both sides within the bounds and its interval holds
    the fitted value, whatever the Jacobian says; then the profile std relative to the value: yes / weakly / no
    (``_verdict``)."""
    if not (summary["rises_lower"] and summary["rises_upper"] and summary["contains_fit"]):
        return "no"
    return _verdict(summary["std"] / abs(value) if value else math.inf)


def latency_profile(rfun_at, x_fit: np.ndarray, lat_range, lo, hi, lower_is_physical: bool,
                    threshold: float = PROFILE_DCHI2) -> dict:
    """The integer latency's profile, as the continuous ones: at every latency of the range the continuous
    parameters re-optimised (``_lm_batch`` from the fit; ``rfun_at(L)``: (P, n) -> residuals at latency L);
    the interval is the latencies within ``threshold`` of the minimum; identified only when that is one
    latency and the profile rises on both sides within the range (below a lower bound of 0 there is no latency,
    so a best latency of 0 needs only the upper side)."""
    lats = list(lat_range)
    chi = np.empty(len(lats))
    X = np.repeat(np.asarray(x_fit, dtype=float)[None], len(lats), axis=0)
    free = np.arange(len(x_fit))
    for j, L in enumerate(lats):  # one small batch each (a latency is a different residual map)
        X[j:j + 1], chi[j:j + 1] = _lm_batch(rfun_at(L), X[j:j + 1], free, lo, hi)
    d = chi - chi.min()
    inside = [L for L, v in zip(lats, d) if v < threshold]
    best = lats[int(np.argmin(chi))]
    bi = lats.index(best)
    rises_lower = (best > lats[0] and float(d[:bi].max()) >= PROFILE_DECISIVE) or (lower_is_physical and best == 0)
    rises_upper = best < lats[-1] and float(d[bi + 1:].max()) >= PROFILE_DECISIVE
    order = np.sort(chi)
    ident = "yes" if (len(inside) == 1 and rises_lower and rises_upper) else "no"
    return {"values": lats, "chi2": chi.tolist(), "interval": [min(inside), max(inside)], "best": int(best),
            "rises_lower": bool(rises_lower), "rises_upper": bool(rises_upper),
            "next_best_dchi2": float(order[1] - order[0]) if len(order) > 1 else math.inf, "identified": ident,
            "others": X}


def calibrate(spec_path: str | Path, out: str | Path | None = None, *, quiet: bool = False,
              progress: bool = True, bootstrap_replicates: int | None = None, backend=None,
              overwrite: bool = False) -> Path:
    """Fit the spec's free parameters to its log; write the outputs of the module docstring. ``overwrite``:
    write into a non-empty ``out``."""
    from ..fileio import discard_unused_outputs

    with discard_unused_outputs():
        return _calibrate(spec_path, out, quiet, progress, bootstrap_replicates, backend, overwrite)


def _calibrate(spec_path, out, quiet, progress, bootstrap_replicates, backend, overwrite) -> Path:
    from ..config import versions, write_run_record
    from ..fileio import atomic_write_text, output_dir

    t0 = time.perf_counter()
    spec = load_spec(spec_path)
    if bootstrap_replicates is not None:
        if isinstance(bootstrap_replicates, bool) or bootstrap_replicates < 0 or bootstrap_replicates == 1:
            raise UserInputError(f"--bootstrap {bootstrap_replicates}: 0 (no bootstrap) or at least 2 replicates "
                                 "(a spread needs two; 20 or more for a 95 % interval worth reading)")
        spec = dataclasses.replace(spec, bootstrap=int(bootstrap_replicates))
    settings = {"spec": str(Path(spec.path).resolve()), "bootstrap": spec.bootstrap}
    if spec.targets is not None:
        if spec.bootstrap:
            raise ConfigError(f"{spec.path}: bootstrap resamples a log's noise; a target-metric fit has no log "
                              "(drop bootstrap, or fit a log)")
        return fit_metrics(spec, out, quiet=quiet, progress=progress, overwrite=overwrite)
    if any(f.log_scale for f in spec.free):
        raise ConfigError(f"{spec.path}: log_scale is for target-metric fits; a log fit searches linear bounds")
    log = read_log(_resolve(spec, spec.log))
    cfg = base_config(spec)
    base = base_plant(spec)
    if abs(np.diff(log.t).mean() - base.control_period) > 1e-6 * base.control_period + 1e-9:
        raise UserInputError(f"the log's frame period {np.diff(log.t).mean():.6g} s differs from the base config's "
                             f"camera period {base.control_period:.6g} s: set plant.sensor.camera_rate in the base "
                             "config to the rig's camera rate")
    _check_log_length(spec, log)
    outdir = output_dir(out, "calibrate", overwrite, command="calibrate", settings=settings)
    sigma = _noise(spec, base)
    fit = _fit_log(spec, base, log, sigma, progress)
    cont, names, lo, hi, lat_range, lat_free, de, polished, ls, latency, profile, x_fit, resid, sim_of, \
        evals, scale = (getattr(fit, k) for k in (
            "cont", "names", "lo", "hi", "lat_range", "lat_free", "de", "polished", "ls", "latency", "profile",
            "x_fit", "resid", "sim_of", "evals", "scale"))
    minima = _distinct_minima(polished, names, lo, hi)
    refit = None
    for attempt in range(2):
        r_fit = resid(x_fit)
        m, nfree = r_fit.size, len(x_fit)
        chi2 = float(np.sum(r_fit ** 2))
        s2 = chi2 / max(m - nfree, 1)
        # The covariance of the estimator, a sandwich A+ B A+ (A = J^T J in the spec's noise units, B = J^T S J
        # with S each channel's residual variance at the fit): the fit weighs the channels by the spec's noise
        # levels, which need not be the log's. One global factor s^2 A+ (as before) let noise-free encoders pull
        # s^2 to ~0.35 and understated the camera-fitted parameters' spread ~2x (the recovery study of
        # benchmarks/bench_calibrate.py). One SVD of J in bound-scaled units also gives the blind directions
        # (a singular value below 1e-6 of the largest).
        js = fit.jac * scale
        _, svs, vts = np.linalg.svd(js, full_matrices=False)
        a_pinv = (vts.T / np.where(svs > svs[0] * 1e-10, svs ** 2, np.inf)) @ vts
        row_var = np.repeat(np.mean(r_fit.reshape(3, log.frames) ** 2, axis=1), log.frames)
        jw = js * np.sqrt(row_var)[:, None]
        cov = a_pinv @ (jw.T @ jw) @ a_pinv * np.outer(scale, scale)
        std = np.sqrt(np.maximum(np.diag(cov), 0.0))
        blind = np.zeros(nfree, dtype=bool)
        for kk in range(nfree):
            if svs[kk] < 1e-6 * svs[0]:
                blind |= np.abs(vts[kk]) > 0.3
        with np.errstate(invalid="ignore", divide="ignore"):
            corr = cov / np.outer(std, std)
        std = np.where(blind, np.inf, std)  # the data does not see it: no finite uncertainty, not a false 0
        # The verdict: chi2 profiles (see PROFILE_DCHI2), each channel's residuals over max(its stated noise level,
        # its residual RMS at the fit), so that a log noisier than the spec says cannot sharpen a profile (a quieter
        # one keeps the stated level: conservative). The others are re-optimised at every profile point.
        prof_sigma = sigma * np.sqrt(np.maximum(np.mean(r_fit.reshape(3, log.frames) ** 2, axis=1), 1.0))
        before = evals["replayed_plants"]
        t_prof = time.perf_counter()

        def rfun_at(L):
            return lambda X: np.concatenate([residuals(sim_of(X[k:k + PROFILE_CHUNK]), log, L, prof_sigma)
                                             for k in range(0, len(X), PROFILE_CHUNK)])

        chi_fit_p = float(np.sum(rfun_at(latency)(x_fit[None]) ** 2))
        profiles, prof_best = {}, {}
        for i, f in enumerate(cont[:-1]):  # the MO's start position (a nuisance) is not profiled
            local = std[i] if np.isfinite(std[i]) else PROFILE_FD * scale[i]
            near = float(np.clip(0.5 * local, 1e-4 * scale[i], 0.05 * scale[i]))
            with np.errstate(invalid="ignore", divide="ignore"):
                slope = cov[:, i] / cov[i, i] if np.isfinite(std[i]) and cov[i, i] > 0 else None
            pr = profile_parameter(rfun_at(latency), x_fit, chi_fit_p, lo, hi, i, near, slope)
            # every point at its best latency (the others re-optimised at the fit's latency)
            sims = [sim_of(pr["others"][k:k + PROFILE_CHUNK]) for k in range(0, len(pr["others"]), PROFILE_CHUNK)]
            all_lat = np.stack([np.concatenate([np.sum(residuals(sm, log, L, prof_sigma) ** 2, axis=1) for sm in sims])
                                for L in lat_range], axis=1) if lat_free else pr["chi2"][:, None]
            chi_p = np.minimum(pr["chi2"], all_lat.min(axis=1))
            summ = profile_summary(pr["values"], chi_p, float(x_fit[i]))
            jb = int(np.argmin(chi_p))
            prof_best[f.param] = (float(chi_p[jb]), pr["others"][jb],
                                  int(lat_range[int(np.argmin(all_lat[jb]))]) if lat_free else latency)
            profiles[f.param] = {"values": pr["values"].tolist(), "chi2": chi_p.tolist(),
                                 "dchi2": (chi_p - chi_p.min()).tolist(),
                                 "latency": [int(lat_range[k]) for k in np.argmin(all_lat, axis=1)] if lat_free
                                 else None, **summ}
        lat_prof = None
        if lat_free:
            lat_prof = latency_profile(rfun_at, x_fit, lat_range, lo, hi, lower_is_physical=True)
        prof_cost = {"plants": evals["replayed_plants"] - before, "seconds": time.perf_counter() - t_prof,
                     "noise": prof_sigma.tolist(), "threshold_dchi2": PROFILE_DCHI2,
                     "fit_chi2": chi_fit_p}
        if lat_free:
            j = int(np.argmin(lat_prof["chi2"]))
            prof_best["sensor.latency_frames"] = (float(lat_prof["chi2"][j]), lat_prof["others"][j], lat_range[j])
        # A profile point below the fit by more than the threshold: the fit is not the global minimum (a small
        # search can end in a secondary basin; measured: drive coupling 0.90 against a hidden 1.28, chi2 170.5
        # against 147.1 at the truth, with the coupling's profile at 1.24-1.27). Polish once from the lowest
        # such point and redo the verdict there; a fit still outside a profile's interval is not identified.
        k_best = min(prof_best, key=lambda k: prof_best[k][0]) if prof_best else None
        if attempt == 0 and k_best is not None and prof_best[k_best][0] < chi_fit_p - PROFILE_DCHI2:
            c_old = float(np.sum(resid(x_fit) ** 2))
            x_fit, latency, jac, profile, resid = fit.refit(prof_best[k_best][1])
            fit.jac = jac
            refit = {"from_profile_of": k_best, "chi2_before": c_old, "chi2_after": float(np.sum(resid(x_fit) ** 2)),
                     "profile_chi2": prof_best[k_best][0], "seconds": prof_cost["seconds"]}
            continue
        break
    params = {}
    for i, f in enumerate(cont):
        at_bound = bool(min(x_fit[i] - lo[i], hi[i] - x_fit[i]) < 1e-6 * scale[i])
        local_rel = std[i] / abs(x_fit[i]) if x_fit[i] != 0 else math.inf
        entry = {"value": float(x_fit[i]), "lower": f.lower, "upper": f.upper, "at_bound": at_bound,
                 "local_std": float(std[i]), "local_rel_std": float(local_rel)}
        if f.param in profiles:
            pr = profiles[f.param]
            entry |= {"std": pr["std"], "rel_std": pr["std"] / abs(x_fit[i]) if x_fit[i] else math.inf,
                      "interval95": pr["interval"], "identified": profile_verdict(pr, float(x_fit[i])),
                      "profile": {k: pr[k] for k in ("rises_lower", "rises_upper", "max_rise", "contains_fit",
                                                     "best_value")}}
        else:  # the nuisance start position: the local std only
            entry |= {"std": float(std[i]), "rel_std": float(local_rel), "identified": _verdict(local_rel)}
        params[f.param] = entry
    # A parameter the Jacobian does not see at the fit may still act elsewhere in its range (friction acts
    # only when the MO slides): scan it across its bounds, the rest held at the fit, in one batch.
    for i in np.flatnonzero(blind):
        grid = np.linspace(lo[i], hi[i], RANGE_SCAN)
        pts = np.repeat(x_fit[None], RANGE_SCAN, axis=0)
        pts[:, i] = grid
        d = np.sum(residuals(sim_of(pts), log, latency, sigma) ** 2, axis=1) - chi2
        params[names[i]]["range_scan"] = {"max_dchi2": float(d.max()), "at": float(grid[int(np.argmax(d))]),
                                          "acts": bool(d.max() > 1.0)}
    boot = None
    if spec.bootstrap:
        boot = bootstrap(spec, x_fit, latency, _channel_rms(r_fit, sigma, log.frames), backend=backend,
                         progress=progress)
        for i, f in enumerate(cont):
            col = boot["values"][:, i]
            q = np.percentile(col, [2.5, 97.5])
            pb = params[f.param]
            # a robust spread (1.4826 MAD): a refit that ends in another basin widens the interval, not the std
            pb["bootstrap"] = {"std": float(1.4826 * np.median(np.abs(col - np.median(col)))),
                               "ci95": [float(q[0]), float(q[1])], "values": [float(v) for v in col]}
            # the verdict takes the larger of the two uncertainties (the bootstrap cannot make a flat profile
            # identifiable)
            rel = max(pb["rel_std"], pb["bootstrap"]["std"] / abs(pb["value"]) if pb["value"] else math.inf)
            if pb["identified"] != "no":
                pb["identified"] = _verdict(rel)
    trade = [(names[i], names[j], float(corr[i, j])) for i in range(nfree) for j in range(i + 1, nfree)
             if np.isfinite(corr[i, j]) and abs(corr[i, j]) > TRADE_OFF_CORR]
    lat_info = None
    if lat_free:
        lat_info = {"value": int(latency),
                    "profile_chi2": {int(L): float(c) for L, c in zip(lat_range, lat_prof["chi2"])},
                    "fixed_others_chi2": {int(L): float(c) for L, c in zip(lat_range, profile)},
                    "next_best_dchi2": lat_prof["next_best_dchi2"], "interval95": lat_prof["interval"],
                    "rises_lower": lat_prof["rises_lower"], "rises_upper": lat_prof["rises_upper"],
                    "identified": lat_prof["identified"]}
        if lat_prof["best"] != latency:
            lat_info["profile_best"] = lat_prof["best"]  # re-optimised, another latency fits better
        if boot is not None:
            lat_info["bootstrap_same"] = float(np.mean(boot["latency"] == latency))
    nuisance = {X0: params.pop(X0)}
    values = {f.param: params[f.param]["value"] for f in cont if f.param != X0}
    if lat_free:
        values["sensor.latency_frames"] = int(latency)
    calibrated = _calibrated_config(cfg, values)
    sim = sim_of(x_fit)
    rep = {"spec": str(spec.path), "log": str(_resolve(spec, spec.log)), "frames": log.frames,
           "noise": dict(zip(("x_cam", "x_m", "theta_m"), sigma.tolist())), "parameters": params,
           "nuisance": nuisance,
           "latency": lat_info, "trade_offs": trade, "correlation": corr.tolist(), "chi2": chi2,
           "chi2_per_dof": s2, "chi2_per_channel": {k: float(np.sum(v ** 2) / log.frames) for k, v in
                                                    zip(("x_cam", "x_m", "theta_m"), np.split(r_fit, 3))},
           "residual_rms": {k: float(np.sqrt(np.mean(v ** 2))) for k, v in
                                                zip(("x_cam", "x_m", "theta_m"), np.split(r_fit * np.repeat(sigma, log.frames), 3))},
           "optimiser": {"de_generations": int(de.nit), "de_chi2": float(de.fun), "ls_status": int(ls.status),
                         "ls_nfev": int(sum(d["ls"].nfev for d in polished)), "ls_starts": len(polished),
                         "replayed_plants": evals["replayed_plants"], "encoder_start": fit.encoder_start,
                         "pattern_polish": fit.pattern, "refit_from_profile": refit},
           "profiles": {k: {kk: vv for kk, vv in v.items()} for k, v in profiles.items()},
           "profile_cost": prof_cost,
           "minima": minima,
           "bootstrap": None if boot is None else {"replicates": len(boot["latency"]), "backend": boot["backend"],
                                                   "noise_rms": boot["rms"].tolist()},
           "wall_seconds": time.perf_counter() - t0, "versions": versions()}
    atomic_write_text(outdir / "calibration.json", json.dumps(_finite_json(rep), indent=2, allow_nan=False))
    atomic_write_text(outdir / "calibrated.yaml", calibrated)
    idx = np.maximum(np.arange(log.frames) - int(latency), 0)
    rows = ["t,x_cam,x_cam_sim,x_m,x_m_sim,theta_m,theta_m_sim"] + [
        f"{log.t[k]!r},{log.x_cam[k]!r},{sim['x'][0, idx[k]]!r},{log.x_m[k]!r},{sim['x_m'][0, k]!r},"
        f"{log.theta_m[k]!r},{sim['theta_m'][0, k]!r}" for k in range(log.frames)]
    atomic_write_text(outdir / "residuals.csv", "\n".join(rows) + "\n")
    _figure(outdir / "fit.png", log, sim, idx)
    _profiles_figure(outdir / "profiles.png", rep)
    md = _report_md(rep)
    atomic_write_text(outdir / "report.md", md)
    write_run_record(outdir, make_config(_yaml_load(calibrated)), {"seed": spec.seed}, {"spec": str(spec.path)})
    if not quiet:
        print(md)
        print(f"wrote {outdir}/report.md, calibration.json, calibrated.yaml, residuals.csv, fit.png")
    return outdir


def _check_log_length(spec: CalibrationSpec, log: RunLog) -> None:
    """The boundary of what a log can say: the camera frames after the largest latency tried must outnumber
    the fitted continuous parameters (the spec's and the MO's start), or the fit is not over-determined and
    its uncertainties mean nothing."""
    lat = [f for f in spec.free if f.integer]
    lat_max = int(round(lat[0].upper)) if lat else int(base_plant(spec).sensor.latency_frames)
    n = len(_continuous(spec)) + 1
    if log.frames - lat_max <= n:
        raise UserInputError(f"{_resolve(spec, spec.log)}: {log.frames} frames cannot identify {n} parameters "
                             f"({', '.join(f.param for f in _continuous(spec))} and the start position) with "
                             f"latencies up to {lat_max} frames: the log needs more than {n + lat_max} frames "
                             "(record a longer run)")


def _verdict(rel: float) -> str:
    """Identifiability from a relative standard deviation (the report's footnote states the thresholds)."""
    return "no" if not rel < UNIDENTIFIED_REL else ("yes" if rel < IDENTIFIED_REL else "weakly")


def _channel_rms(r_fit: np.ndarray, sigma: np.ndarray, frames: int) -> np.ndarray:
    """Each channel's residual RMS at the fit (m, m, rad): the noise levels the bootstrap resamples."""
    return np.sqrt(np.mean((r_fit.reshape(3, frames) * sigma[:, None]) ** 2, axis=1))


def bootstrap(spec: CalibrationSpec, x_fit: np.ndarray, latency: int, rms: np.ndarray, *, backend=None,
              progress: bool = False) -> dict:
    """Parametric bootstrap: ``spec.bootstrap`` synthetic logs, each the fitted model's replay with fresh
    Gaussian noise of every channel's residual RMS, refitted from scratch (DE and polish, as the log). The
    spread of the refits is the uncertainty the data and the whole fit procedure give, including what a
    linearisation misses (a second basin, a parameter that acts in only part of its range). Replicate b's
    noise comes from ``SeedSequence(spec.seed).spawn(B)[b]``; replicates fan out through ``backend`` (the
    execution layer; default: this process)."""
    units = [{"spec": str(spec.path), "x_fit": [float(v) for v in x_fit], "latency": int(latency),
              "rms": [float(v) for v in rms], "replicate": b, "replicates": int(spec.bootstrap),
              "overrides": {"popsize": spec.popsize, "maxiter": spec.maxiter, "polish_starts": spec.polish_starts}}
             for b in range(spec.bootstrap)]
    be = backend or LocalBackend()
    res = ordered_map(be, _bootstrap_unit, units, "calibrate (bootstrap refits)", progress)
    return {"values": np.array([r["x"] for r in res]), "latency": np.array([r["latency"] for r in res]),
            "rms": np.asarray(rms), "backend": be.name}


def _bootstrap_unit(unit: dict) -> dict:
    """One bootstrap replicate (a unit of the execution layer: plain data in, plain data out)."""
    spec = dataclasses.replace(load_spec(unit["spec"]), **unit["overrides"])
    log = read_log(_resolve(spec, spec.log))
    base = base_plant(spec)
    names = [f.param for f in _continuous(spec)] + [X0]
    sim = replay(base, names, np.array([unit["x_fit"]]), log)
    seq = np.random.SeedSequence(spec.seed).spawn(unit["replicates"])[unit["replicate"]]
    rng = np.random.default_rng(seq)
    k, rms = log.frames, unit["rms"]
    idx = np.maximum(np.arange(k) - int(unit["latency"]), 0)
    synth = dataclasses.replace(log, x_cam=sim["x"][0, idx] + rng.normal(0.0, rms[0], k),
                                x_m=sim["x_m"][0] + rng.normal(0.0, rms[1], k),
                                theta_m=sim["theta_m"][0] + rng.normal(0.0, rms[2], k))
    fit = _fit_log(spec, base, synth, _noise(spec, base))
    return {"x": [float(v) for v in fit.x_fit], "latency": int(fit.latency)}


def _de(spec, objective, lo, hi, tol: float, **kw):
    """SciPy's differential evolution as every fit here runs it: a whole population per call (``objective``
    maps (n_params, S) to (S,)), Latin-hypercube start, the spec's popsize, generations and seed, and no
    polish of its own (least squares follows)."""
    from scipy.optimize import differential_evolution

    return differential_evolution(objective, list(zip(lo, hi)), vectorized=True, updating="deferred",
                                  popsize=spec.popsize, maxiter=spec.maxiter, seed=spec.seed, polish=False, tol=tol,
                                  init="latinhypercube", **kw)


def _polish_starts(de, lo, hi, starts, n: int, seed: int, extra=()) -> list[np.ndarray]:
    """``n`` least-squares starts: DE's best, the ``extra`` points (the encoder-basin start), the spec's
    start point (when every parameter has one), then points of a scrambled Sobol sequence over the bounds
    (seeded), so that every basin wider than about 1/n of the box gets a start of its own whatever DE
    converged to."""
    from scipy.stats import qmc

    chosen = [np.asarray(de.x, dtype=float)] + [np.asarray(x, dtype=float) for x in extra][:max(n - 1, 0)]
    if all(v is not None for v in starts) and len(chosen) < n:
        chosen.append(np.asarray(starts, dtype=float))
    k = n - len(chosen)
    if k > 0:
        u = qmc.Sobol(len(lo), scramble=True, seed=seed).random(1 << max(int(np.ceil(np.log2(k))), 0))[:k]
        chosen += list(lo + u * (hi - lo))
    return chosen


def _distinct_minima(polished: list[dict], names: list[str], lo, hi) -> list[dict]:
    """The polish's end points, best first, one per minimum: points within 1 % of the bound ranges, or
    with the same chi2 to 1e-6 (they differ only where the data is blind), are one minimum."""
    out: list[dict] = []
    for d in polished:
        x = d["ls"].x
        if any(np.max(np.abs(x - np.array(list(m["values"].values()))) / (hi - lo)) < 0.01
               or abs(d["chi2"] - m["chi2"]) <= 1e-6 * m["chi2"] for m in out):
            continue
        out.append({"chi2": d["chi2"], "latency": int(d["latency"]), "values": dict(zip(names, map(float, x)))})
    return out


def _finite_json(o):
    """Plain JSON: a non-finite number (an unbounded uncertainty) becomes null."""
    if isinstance(o, dict):
        return {str(k): _finite_json(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite_json(v) for v in o]
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def _yaml_load(text: str) -> dict:
    import yaml

    return yaml.safe_load(text)


def _calibrated_config(cfg, values: dict) -> str:
    """The base env config with the fitted values, as YAML an env accepts (the full resolved config)."""
    import yaml

    from ..scenarios import apply_perturbation

    plant = apply_perturbation(cfg.plant, {k: (int(v) if k == "sensor.latency_frames" else v)
                                           for k, v in values.items()})
    from ..scenarios import RandomizationParams

    # the fitted plant is the rig's: the base config's randomisation (spreads around the old values) is dropped
    none = RandomizationParams(enabled=False, perturbations=())
    raw = to_dict(dataclasses.replace(cfg, plant=plant, randomization=none))
    head = "# Written by magnav calibrate: the base config with the fitted values " + \
        ", ".join(f"{k} = {v:.6g}" for k, v in values.items()) + \
        "\n# and without its randomisation (add perturbations around the fitted plant if you want them)\n"
    return head + yaml.safe_dump(raw, sort_keys=False)


def _report_md(rep: dict) -> str:
    boot = rep.get("bootstrap")
    md = ["# magnav calibrate", "", f"Log {rep['log']} ({rep['frames']} frames), spec {rep['spec']}.", "",
          "| parameter | fitted | profile 95 % interval | std | rel. std | local rel. std (Jacobian) | "
          + ("bootstrap rel. std | bootstrap 95 % | " if boot else "") + "bounds | identified |",
          "|---|---|---|---|---|---|" + ("---|---|" if boot else "") + "---|---|"]

    def pct(v):
        return f"{100 * v:.2f} %" if v is not None and math.isfinite(v) else "unbounded"

    for k, p in rep["parameters"].items():
        iv = p["interval95"]
        open_ = ("" if p["profile"]["rises_lower"] else "(") + "bound" + ("" if p["profile"]["rises_upper"] else ")")
        ivs = f"[{iv[0]:.4g}, {iv[1]:.4g}]" + ("" if open_ == "bound" else " (reaches a bound)")
        std = f"{p['std']:.3g}" if math.isfinite(p["std"]) else "-"
        bcol = ""
        if boot:
            b = p["bootstrap"]
            bcol = (f"{100 * b['std'] / abs(p['value']):.2f} % | " if p["value"] else "- | ") + \
                f"[{b['ci95'][0]:.4g}, {b['ci95'][1]:.4g}] | "
        md.append(f"| {k} | {p['value']:.6g} | {ivs} | {std} | {pct(p['rel_std'])} | {pct(p['local_rel_std'])} | "
                  f"{bcol}[{p['lower']:g}, {p['upper']:g}]{' (at bound)' if p['at_bound'] else ''} | "
                  f"{p['identified']} |")
    lat = rep["latency"]
    if lat:
        same = f"; the same in {100 * lat['bootstrap_same']:.0f} % of the refits" if "bootstrap_same" in lat else ""
        iv = lat["interval95"]
        md.append(f"| sensor.latency_frames | {lat['value']} | [{iv[0]}, {iv[1]}] | - | - | - | "
                  + ("- | - | " if boot else "") + f"profiled | {lat['identified']} (next best chi2 "
                  f"+{lat['next_best_dchi2']:.3g}{same}) |")
    pc = rep["profile_cost"]
    md += ["", f"Identifiability from chi2 profiles: each parameter held at {PROFILE_GRID} values across its bounds "
           "and at values stepping away from the fit, the others re-optimised at every point (batched "
           f"Levenberg-Marquardt, {PROFILE_LM_ITERS} iterations from the fit); the interval is where the profile "
           f"stays within +{pc['threshold_dchi2']:g} of its minimum (chi2(1)'s 95 % level) and the std is its width "
           f"/ 3.92. A parameter whose profile does not rise past {pc['threshold_dchi2']:g}, and to "
           f"{PROFILE_DECISIVE:g} somewhere, on both sides within its bounds (or whose interval misses the fit) is "
           "**not identifiable** whatever its local (Jacobian) std says. Profiles in profiles.png and "
           f"calibration.json ({pc['plants']} plants replayed, {pc['seconds']:.1f} s). Channel noise levels of the "
           "profiles (max of the stated level and the fit's residual RMS): "
           + ", ".join(f"{k} {v:.3g}" for k, v in zip(("x_cam", "x_m", "theta_m"), pc["noise"])) + "."]
    rf = rep["optimiser"].get("refit_from_profile")
    if rf:
        md += ["", f"The profile of {rf['from_profile_of']} found chi2 {rf['profile_chi2']:.1f}, below the first fit's "
               f"{rf['chi2_before']:.1f} by more than the threshold: the fit was polished again from there (chi2 "
               f"{rf['chi2_after']:.1f}) and every profile redone."]
    for k, p in rep["parameters"].items():
        if not p["profile"]["contains_fit"]:
            md += ["", f"{k}: the profile reached a lower chi2 at {p['profile']['best_value']:.4g} than the fit: "
                   "the fit is not the global minimum along it, so it is not identified (refit with more DE "
                   "generations or polish starts)."]
    for k, p in rep["parameters"].items():
        sc = p.get("range_scan")
        if sc and sc["acts"]:
            md += ["", f"{k}: the Jacobian does not see it at the fit, but it acts in part of its range (chi2 "
                   f"+{sc['max_dchi2']:.3g} at {sc['at']:.4g}, the rest held at the fit). The other parameters can "
                   "trade off with it there: fix it, narrow its bounds, or run the bootstrap (`bootstrap: 20`) "
                   "before trusting their uncertainties."]
    if boot:
        md += ["", f"Bootstrap: {boot['replicates']} synthetic logs (the fit's replay plus fresh noise at each "
               "channel's residual RMS), each refitted from scratch; its spread includes what the Jacobian's "
               "linearisation misses. Its std is robust (1.4826 x the median absolute deviation); its 95 % "
               "interval (percentiles) also holds refits that ended in another basin. The verdict uses the "
               "larger of the Jacobian's and the bootstrap's std."]
    x0 = rep["nuisance"][X0]
    md += ["", f"Nuisance: the MO's start position {x0['value'] * 1e3:.4f} ± {x0['std'] * 1e3:.4f} mm (fitted with the "
           "rest; the log has only a noisy camera sample of it)."]
    per = ", ".join(f"{k} {v:.3f}" for k, v in rep["chi2_per_channel"].items())
    md += ["", f"chi2 = {rep['chi2']:.1f} ({rep['chi2_per_dof']:.3f} per degree of freedom; per frame and channel: "
           f"{per}; about 1 where the model fits and the channel's noise level is right, far below 1 for a "
           "channel noisier on paper than in the log). Residual RMS: " +
           ", ".join(f"{k} {v:.3g}" for k, v in rep["residual_rms"].items()) + "."]
    if rep["trade_offs"]:
        md += ["", "Parameters that trade off (|correlation| > 0.95): " +
               "; ".join(f"{a} and {b} ({c:+.3f})" for a, b, c in rep["trade_offs"]) + "."]
    mins = rep.get("minima") or []
    if len(mins) > 1:
        best = mins[0]["values"]
        other = []
        for m in mins[1:]:
            moved = sorted(((abs(v / best[k] - 1.0) if best[k] else abs(v), k, v) for k, v in m["values"].items()
                            if k != X0), reverse=True)[:2]
            other.append(f"chi2 +{m['chi2'] - mins[0]['chi2']:.3g} at " + ", ".join(f"{k} {v:.4g}" for _, k, v in moved))
        md += ["", f"Other local minima (least squares from {rep['optimiser']['ls_starts']} starts; the fit is the "
               "lowest): " + "; ".join(other) + ". A small chi2 gap means a second parameter set explains the log "
               "almost as well: check it before trusting the fit."]
    md += ["", f"Identified: a profile rising on both sides and its rel. std < {100 * IDENTIFIED_REL:.0f} % yes, "
           f"< {100 * UNIDENTIFIED_REL:.0f} % weakly, otherwise no (the data cannot pin it down within its bounds). "
           "The local std linearises chi2 at the fit and is shown for comparison only: where chi2 is flat or "
           "jagged it claims a precision the data does not have. Optimiser: "
           f"{rep['optimiser']['de_generations']} DE generations, {rep['optimiser']['ls_nfev']} least-squares "
           f"evaluations from {rep['optimiser']['ls_starts']} starts, {rep['optimiser']['replayed_plants']} plants replayed in {rep['wall_seconds']:.1f} s."]
    enc = rep["optimiser"].get("encoder_start")
    if enc:
        md[-1] += (" One start is the encoder basin's: a DE on the encoder channels alone over the parameters "
                   "they respond to put " + ", ".join(f"{k} at {v:.4g}" for k, v in enc.items()) + ".")
    return "\n".join(md) + "\n"


def _figure(path: Path, log: RunLog, sim: dict, idx: np.ndarray) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..fileio import save_figure

    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for ax, (meas, s, lab, f) in zip(axes, ((log.x_cam, sim["x"][0, idx], "x_cam (mm)", 1e3),
                                            (log.x_m, sim["x_m"][0], "x_m (mm)", 1e3),
                                            (log.theta_m, sim["theta_m"][0], "theta_m (deg)", 180 / math.pi))):
        ax.plot(log.t, meas * f, ".", ms=2, label="log")
        ax.plot(log.t, s * f, "-", lw=1, label="calibrated model")
        ax.set_ylabel(lab)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle("measured against simulated (recorded setpoints replayed)")
    save_figure(fig, path)


def _profiles_figure(path: Path, rep: dict) -> None:
    """One panel per profiled parameter (and the latency): chi2 above the profile's minimum against the
    value, the threshold, the 95 % interval and the fitted value."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..fileio import save_figure

    panels = list(rep["profiles"].items())
    lat = rep.get("latency")
    n = len(panels) + (lat is not None)
    cols = min(n, 3)
    fig, axes = plt.subplots(-(-n // cols), cols, figsize=(4.2 * cols, 3.2 * -(-n // cols)), squeeze=False)
    thr = rep["profile_cost"]["threshold_dchi2"]
    for ax, (k, pr) in zip(axes.flat, panels):
        ax.plot(pr["values"], pr["dchi2"], ".-", lw=1, ms=4)
        ax.axhline(thr, color="tab:red", lw=0.8, ls="--")
        ax.axvspan(*pr["interval"], color="tab:green", alpha=0.15)
        ax.axvline(rep["parameters"][k]["value"], color="k", lw=0.8)
        ax.set_yscale("symlog", linthresh=10.0)
        ax.set_ylim(bottom=-0.5)
        ax.set_title(f"{k}: {rep['parameters'][k]['identified']}", fontsize=9)
        ax.set_xlabel("value")
    if lat is not None:
        ax = axes.flat[len(panels)]
        ls_ = [int(v) for v in lat["profile_chi2"]]
        c = np.array(list(lat["profile_chi2"].values()))
        ax.plot(ls_, c - c.min(), "o-", ms=4)
        ax.axhline(thr, color="tab:red", lw=0.8, ls="--")
        ax.set_yscale("symlog", linthresh=10.0)
        ax.set_ylim(bottom=-0.5)
        ax.set_title(f"sensor.latency_frames: {lat['identified']}", fontsize=9)
        ax.set_xlabel("frames")
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    for ax in axes[:, 0]:
        ax.set_ylabel("chi2 - min (others re-optimised)")
    fig.suptitle(f"chi2 profiles (dashed: +{thr:g}, the 95 % level; shaded: the 95 % interval; line: the fit)",
                 fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)


def _ticker(bar):
    """A DE callback that advances the bar and returns None (a true return value would stop DE)."""
    if bar is None:
        return None

    def tick(*_args, **_kw) -> None:
        bar.update(1)

    return tick


# ----------------------------------------------------------------------------------------- target metrics
@dataclass(frozen=True)
class Setting:
    name: str
    config: object  # EnvConfig of the setting (scenario, randomisation) on the spec's base plant
    trials: int
    targets: dict  # mode -> {metric: value (SI)}


def load_targets(spec: CalibrationSpec) -> tuple[list[Setting], float, int]:
    """The target-metrics file: ``tolerance`` (relative), ``trial_seed`` and ``settings`` (name -> config,
    trials, targets per scripted mode and metric, SI units; null = not printed); optional
    ``report_trial_seed``: the fitted values are also scored on those trials (``_load_targets``)."""
    return _load_targets(spec)[:3]


def _load_targets(spec: CalibrationSpec) -> tuple[list[Setting], float, int, int | None]:
    from ..controllers import POLICIES
    from ..metrics import KEYS
    from .benchmark import config_root

    p = _resolve(spec, spec.targets)
    if not p.is_file() and (config_root() / spec.targets).is_file():
        p = config_root() / spec.targets
    raw = load_yaml(p)
    unknown = set(raw) - {"tolerance", "trial_seed", "report_trial_seed", "settings"}
    if unknown:
        raise ConfigError(f"{p}: unknown key(s) {sorted(unknown)}; valid: tolerance, trial_seed, report_trial_seed, "
                          "settings")
    tol, seed = float(raw.get("tolerance", 0.15)), raw.get("trial_seed", 7)
    if not tol > 0 or not isinstance(seed, int):
        raise ConfigError(f"{p}: tolerance > 0 and an integer trial_seed needed")
    report_seed = raw.get("report_trial_seed")
    if report_seed is not None and (not isinstance(report_seed, int) or report_seed == seed):
        raise ConfigError(f"{p}: report_trial_seed = {report_seed!r}: an integer other than trial_seed {seed} (the "
                          "fitted values are reported on trials the fit never used)")
    if spec.use_settings:
        missing = sorted(set(spec.use_settings) - set(raw.get("settings") or {}))
        if missing:
            raise ConfigError(f"{spec.path}: use_settings {missing} not in {p}'s settings "
                              f"({sorted(raw.get('settings') or {})})")
    out = []
    for name, st in (raw.get("settings") or {}).items():
        if spec.use_settings and name not in spec.use_settings:
            continue
        if not isinstance(st, dict) or set(st) - {"config", "trials", "targets"} or "targets" not in st:
            raise ConfigError(f"{p}: settings.{name}: a mapping with config, trials, targets")
        tg = {}
        for mode, mets in st["targets"].items():
            if mode not in POLICIES or not isinstance(mets, dict) or set(mets) - set(KEYS):
                raise ConfigError(f"{p}: settings.{name}.targets.{mode}: a scripted mode with metrics of {KEYS}")
            tg[mode] = {k: float(v) for k, v in mets.items() if v is not None}
        cpath = config_root() / st.get("config", "tasks/monte_carlo.yaml")
        base = base_config(spec)
        cfg = dataclasses.replace(make_config(cpath), plant=base.plant)
        trials = int(st.get("trials", 16))
        if not 1 <= trials <= 1000:
            raise ConfigError(f"{p}: settings.{name}.trials = {trials}: 1..1000")
        out.append(Setting(str(name), cfg, trials, tg))
    if not out:
        raise ConfigError(f"{p}: no settings")
    for f in spec.free:
        cp = controller_param(f.param)
        if cp is not None and not any(cp[0] in st.targets for st in out):
            raise ConfigError(f"free parameter {f.param}: no target of {cp[0]} in {p}: the fit cannot see it")
    return out, tol, seed, report_seed


def _to_value(f: FreeParam, u: np.ndarray) -> np.ndarray:
    return 10.0 ** u if f.log_scale else u


def closed_loop_metrics(setting: Setting, mode: str, candidates: list[dict], seeds: list[int]) -> dict:
    """Mean metrics of ``mode`` per candidate parameter set (a dict of plant values), every candidate on the
    same trial seeds (plants of the setting's randomisation, references, noise), all in one rollout."""
    from ..controllers import make_policy
    from .rollout import rollout

    n_c, n_t = len(candidates), len(seeds)
    split = [_split_candidate(c, mode) for c in candidates]
    lat0 = setting.config.plant.sensor.latency_frames
    lats = [int(pl.get("sensor.latency_frames", lat0)) for pl, _ in split]
    # the camera buffer is sized for the longest latency; every trial then sets its own
    cfg = make_config(setting.config, overrides={"plant.sensor.latency_frames": max(lats)})
    extra = [{**pl, "sensor.latency_frames": lat} for (pl, _), lat in zip(split, lats) for _ in range(n_t)]
    gains = {g: np.repeat([gs[g] for _, gs in split], n_t) for g in split[0][1]}  # one value per env
    r = rollout(make_policy(mode, cfg, **gains), cfg, [s for _ in range(n_c) for s in seeds], perturbations=extra)
    means = {k: np.nanmean(v.reshape(n_c, n_t), axis=1) for k, v in r.metrics.items()}
    return means | {"lost": r.terminated.reshape(n_c, n_t).any(axis=1)}


def fit_metrics(spec: CalibrationSpec, out=None, *, quiet: bool = False, progress: bool = True,
                overwrite: bool = False) -> Path:
    """Fit the free parameters so that the scripted modes' mean metrics match the target file (relative
    residuals (sim / target - 1) / tolerance); the integer latency is profiled as in the log fit."""

    from ..config import versions, write_run_record
    from ..fileio import atomic_write_text, output_dir
    from .rollout import trial_seeds

    t0 = time.perf_counter()
    settings, tol, tseed, report_seed = _load_targets(spec)
    cfg = base_config(spec)
    outdir = output_dir(out, "calibrate", overwrite, command="calibrate",
                        settings={"spec": str(Path(spec.path).resolve()), "bootstrap": spec.bootstrap})
    lat_free = [f for f in spec.free if f.integer]
    cont = _continuous(spec)
    lat_range = (list(range(int(round(lat_free[0].lower)), int(round(lat_free[0].upper)) + 1)) if lat_free
                 else [cfg.plant.sensor.latency_frames])
    lo = np.array([math.log10(f.lower) if f.log_scale else f.lower for f in cont])
    hi = np.array([math.log10(f.upper) if f.log_scale else f.upper for f in cont])
    seeds = {st.name: trial_seeds(tseed, st.trials) for st in settings}
    cells = [(st, mode, k, v) for st in settings for mode, mets in st.targets.items() for k, v in mets.items()]
    evals = {"episodes": 0}

    def simulate(u_rows: np.ndarray) -> tuple[np.ndarray, dict]:
        """(S, L) objective and the metrics of every (candidate, latency)."""
        cands = [{**{f.param: float(_to_value(f, u[j])) for j, f in enumerate(cont)}, "sensor.latency_frames": L}
                 for u in np.atleast_2d(u_rows) for L in lat_range]
        sims = {}
        for st in settings:
            for mode in st.targets:
                sims[(st.name, mode)] = closed_loop_metrics(st, mode, cands, seeds[st.name])
                evals["episodes"] += len(cands) * st.trials
        res = np.stack([(sims[(st.name, mode)][k] / v - 1.0) / tol for st, mode, k, v in cells], axis=1)
        lost = np.any([sims[key]["lost"] for key in sims], axis=0)
        # a lost MO is a failed candidate: a large finite penalty (an inf would stall DE's convergence test)
        chi = np.sum(np.nan_to_num(res, nan=1e3) ** 2, axis=1) + np.where(lost, LOST_PENALTY, 0.0)
        return chi.reshape(-1, len(lat_range)), {"res": res, "sims": sims, "cands": cands}

    bar = progress_bar(spec.maxiter, "calibrate (DE generations)", progress)
    starts = [None if f.start is None else (math.log10(f.start) if f.log_scale else f.start) for f in cont]
    x0 = np.array(starts) if all(v is not None for v in starts) else None  # e.g. the preset's own gains
    de = _de(spec, lambda cols: simulate(cols.T)[0].min(axis=1), lo, hi, 1e-6, callback=_ticker(bar), x0=x0)
    if bar is not None:
        bar.close()
    chi, detail = simulate(de.x)
    li = int(np.argmin(chi[0]))
    best = detail["cands"][li]
    rows = []
    for j, (st, mode, k, v) in enumerate(cells):
        simv = float(detail["sims"][(st.name, mode)][k][li])
        rows.append({"setting": st.name, "mode": mode, "metric": k, "target": v, "simulated": simv,
                     "rel_error": simv / v - 1.0, "within_tolerance": bool(abs(simv / v - 1.0) <= tol)})
    orderings = _orderings(detail, settings, li)
    # what each latency does to every mode (at the fitted continuous values): why targets conflict
    per_latency = {f"{st.name} {mode}": {k: [float(v) for v in detail["sims"][(st.name, mode)][k]]
                                         for k in ("Er", "ErMax", "NMax")}
                   for st in settings for mode in st.targets}
    values = {k: v for k, v in best.items() if controller_param(k) is None}  # the plant's: calibrated.yaml
    gains = _fitted_gains(best)  # the controllers': one gains file each
    reported = None
    if report_seed is not None:  # the fitted values on trials the fit never used
        reported = []
        for st in settings:
            rs = trial_seeds(report_seed, st.trials)
            for mode, mets in st.targets.items():
                sim = closed_loop_metrics(st, mode, [best], rs)
                evals["episodes"] += st.trials
                reported += [{"setting": st.name, "mode": mode, "metric": k, "target": v, "simulated": float(sim[k][0]),
                              "rel_error": float(sim[k][0]) / v - 1.0,
                              "within_tolerance": bool(abs(float(sim[k][0]) / v - 1.0) <= tol)}
                             for k, v in mets.items()]
    rep = {"spec": str(spec.path), "targets": spec.targets, "tolerance": tol, "trial_seed": tseed,
           "fitted": {**values, **{k: v for k, v in best.items() if controller_param(k) is not None}},
           "gains_files": sorted(f"gains_{n}.yaml" for n in gains), "chi2": float(chi[0, li]),
           "latency_profile_chi2": {int(L): float(c) for L, c in zip(lat_range, chi[0])},
           "cells": rows, "within_tolerance": sum(r["within_tolerance"] for r in rows), "n_cells": len(rows),
           "orderings_kept": orderings, "per_latency": per_latency, "episodes": evals["episodes"],
           "de_generations": int(de.nit), "wall_seconds": time.perf_counter() - t0, "versions": versions()}
    if reported is not None:
        rep |= {"report_trial_seed": report_seed, "report_cells": reported,
                "report_within_tolerance": sum(r["within_tolerance"] for r in reported)}
    atomic_write_text(outdir / "calibration.json", json.dumps(_finite_json(rep), indent=2, allow_nan=False))
    atomic_write_text(outdir / "calibrated.yaml", _calibrated_config(cfg, values))
    for name, text in gains.items():
        atomic_write_text(outdir / f"gains_{name}.yaml", text)
    md = _metrics_md(rep)
    atomic_write_text(outdir / "report.md", md)
    write_run_record(outdir, make_config(_yaml_load(_calibrated_config(cfg, values))), {"seed": spec.seed},
                     {"spec": str(spec.path)})
    if not quiet:
        print(md)
        print(f"wrote {outdir}/report.md, calibration.json, calibrated.yaml"
              + "".join(f", {f}" for f in rep["gains_files"]))
    return outdir


def _fitted_gains(best: dict) -> dict[str, str]:
    """Per controller with fitted gains: its gains file (the preset's, with the fitted values), which
    ``controllers.policy_from_file`` and every command taking a gains YAML read."""
    import yaml

    from ..controllers.gains import gains_record, load_preset, with_overrides

    per: dict[str, dict] = {}
    for k, v in best.items():
        cp = controller_param(k)
        if cp is not None:
            per.setdefault(cp[0], {})[cp[1]] = float(v)
    out = {}
    for name, vals in per.items():
        rec = gains_record(with_overrides(load_preset(name), vals, name))
        out[name] = (f"# Written by magnav calibrate: {name}'s gains with the fitted "
                     + ", ".join(f"{g} = {v:.6g}" for g, v in vals.items()) + "\n"
                     + yaml.safe_dump({k: v for k, v in rec.items() if v is not None}, sort_keys=False))
    return out


def _orderings(detail, settings, li) -> dict:
    """Does the fit keep the paper's orderings mode3 < mode2 < mode1 (Table 5 claims) per setting and metric?"""
    out = {}
    for st in settings:
        modes = [m for b in ("mode3", "mode2", "mode1") for m in st.targets if m.removesuffix("-paper") == b]
        if len(modes) != 3:
            continue
        for k in ("Er", "ErMax", "In", "NMax"):
            tg = [st.targets[m].get(k) for m in modes]
            if None in tg:
                continue
            sim = [float(detail["sims"][(st.name, m)][k][li]) for m in modes]
            paper_order = sorted(range(3), key=lambda i: tg[i])
            out[f"{st.name} {k}"] = sorted(range(3), key=lambda i: sim[i]) == paper_order
    return out


def _metrics_md(rep: dict) -> str:
    md = ["# magnav calibrate (target metrics)", "", f"Targets {rep['targets']}, tolerance ±{100 * rep['tolerance']:.0f} %, "
          f"trial seed {rep['trial_seed']}.", "", "Fitted: " +
          ", ".join(f"{k} = {v:.4g}" for k, v in rep["fitted"].items()) +
          f" (chi2 {rep['chi2']:.1f} in units of the tolerance; {rep['within_tolerance']} of {rep['n_cells']} targets "
          "within it).", "", "| setting | mode | metric | target | simulated | error | within |", "|---|---|---|---|---|---|---|"]
    from ..metrics import fmt

    for r in rep["cells"]:
        md.append(f"| {r['setting']} | {r['mode']} | {r['metric']} | {fmt(r['metric'], r['target'])} | "
                  f"{fmt(r['metric'], r['simulated'])} | {100 * r['rel_error']:+.1f} % | "
                  f"{'yes' if r['within_tolerance'] else '**no**'} |")
    md += ["", "Latency profile (chi2 at the best continuous values per latency): " +
           ", ".join(f"{k}: {v:.1f}" for k, v in rep["latency_profile_chi2"].items()) + ".", "",
           "Orderings of the targets kept: " + ", ".join(f"{k} {'yes' if v else 'no'}"
                                                       for k, v in rep["orderings_kept"].items()) + ".", "",
           "What each latency does (the other fitted values held): Er / ErMax in mm per latency "
           f"{list(rep['latency_profile_chi2'])} frames", ""]
    for key, mets in rep["per_latency"].items():
        md.append(f"* {key}: " + ", ".join(f"{1e3 * e:.2f} / {1e3 * m:.1f}" for e, m in zip(mets["Er"], mets["ErMax"])))
    if rep.get("report_cells") is not None:
        md += ["", f"### The fitted values on trials the fit never used (trial seed {rep['report_trial_seed']}): "
               f"{rep['report_within_tolerance']} of {len(rep['report_cells'])} targets within ±"
               f"{100 * rep['tolerance']:.0f} %", "", "| setting | mode | metric | target | simulated | error | within |",
               "|---|---|---|---|---|---|---|"]
        md += [f"| {r['setting']} | {r['mode']} | {r['metric']} | {fmt(r['metric'], r['target'])} | "
               f"{fmt(r['metric'], r['simulated'])} | {100 * r['rel_error']:+.1f} % | "
               f"{'yes' if r['within_tolerance'] else '**no**'} |" for r in rep["report_cells"]]
    if rep.get("gains_files"):
        md += ["", "Fitted controller gains: " + ", ".join(rep["gains_files"]) + " (gains files; "
               "`controllers.policy_from_file` reads them)."]
    md += ["",
           f"{rep['episodes']} closed-loop episodes, {rep['de_generations']} DE generations, {rep['wall_seconds']:.0f} s."]
    return "\n".join(md) + "\n"


def recovery_study(n: int, *, backend=None, progress: bool = True) -> list[dict]:
    """How well the shipped example spec recovers ``EXAMPLE_HIDDEN`` over ``n`` noise realisations: the
    example run regenerated with episode seeds 0..n-1 (the camera noise and the plant's start differ), each
    fitted as the example is. Per fit and parameter: the relative error, the reported (profile) relative std,
    the local (Jacobian) one and the verdict. This is what the uncertainties of a single fit should be judged
    against."""
    return ordered_map(backend, _recovery_unit, [{"seed": s} for s in range(n)], "calibrate (recovery fits)",
                       progress)


def recovery_fits(cases: list[dict], *, backend=None, progress: bool = True) -> list[dict]:
    """``recovery_cases``' fits through the execution layer (one unit per case), in order."""
    return ordered_map(backend, _recovery_unit, cases, "calibrate (recovery fits)", progress)


RECOVERY_POLICIES = ("mode1", "mode2", "mode3")
RECOVERY_SCENARIOS = ("bench", "chirp", "triangle", "point_to_point")
# the quick recovery fits of issue 25's test (tests/test_calibrate.py, benchmarks/bench_calibrate.py --draws)
RECOVERY_FRAMES, RECOVERY_SEARCH = 150, {"popsize": 6, "maxiter": 8, "polish_starts": 2}


def recovery_cases(n: int, seed: int = 0, *, frames: int | None = None, search: dict | None = None) -> list[dict]:
    """``n`` hidden parameter sets for ``recovery_study``'s units (issue 25's test): each continuous free
    parameter of the shipped example spec drawn uniformly in the middle 80 % of its bounds, the latency
    uniformly in its integer range, and the fit's start 30 % away from the hidden value (the side that stays
    within the bounds; the sign drawn); the controllers and scenarios cycle through ``RECOVERY_POLICIES`` and
    ``RECOVERY_SCENARIOS``. ``frames``: fit only the log's first frames; ``search``: spec overrides (popsize,
    maxiter, polish_starts) for a quicker search."""
    spec = load_spec(example_spec())
    rng = np.random.default_rng(seed)
    cases = []
    for k in range(n):
        hidden, start = {}, {}
        for f in spec.free:
            if f.integer:
                hidden[f.param] = int(rng.integers(int(f.lower), int(f.upper) + 1))
                continue
            span = f.upper - f.lower
            v = float(rng.uniform(f.lower + 0.1 * span, f.upper - 0.1 * span))
            sides = [s for s in ((1.3, 0.7) if rng.random() < 0.5 else (0.7, 1.3)) if f.lower <= v * s <= f.upper]
            hidden[f.param] = v
            start[f.param] = float(np.clip(v * (sides[0] if sides else 1.3), f.lower, f.upper))
        cases.append({"seed": 100 + 1000 * seed + k, "hidden": hidden, "start": start,  # the episode seed
                      "policy": RECOVERY_POLICIES[k % len(RECOVERY_POLICIES)],
                      "scenario": RECOVERY_SCENARIOS[k % len(RECOVERY_SCENARIOS)], "frames": frames,
                      "search": dict(search or {})})
    return cases


def recovery_verdicts(rows: list[dict]) -> dict:
    """Issue 25's property over recovery fits: of the (fit, parameter) pairs reported identified (yes or
    weakly), how many lie within 3 reported standard deviations of the truth, and which are reported at a
    relative std < 1 % with an error > 10 % (false precision)."""
    ident, within, false_precision, fits_all_within = 0, 0, [], 0
    for r in rows:
        ok = True
        for k, p in r["params"].items():
            if p["identified"] == "no":
                continue
            ident += 1
            inside = abs(p["error"]) <= 3 * p["rel_std"] * abs(1.0 + p["error"])  # std is of the fitted value
            within += inside
            ok &= inside
            if p["rel_std"] < 0.01 and abs(p["error"]) > 0.10:
                false_precision.append((r["seed"], k, p["error"], p["rel_std"]))
        fits_all_within += ok
    return {"fits": len(rows), "identified": ident, "within_3_std": within, "fits_all_within": fits_all_within,
            "false_precision": false_precision}


def _recovery_unit(unit: dict) -> dict:
    """One recovery fit: the example's log and spec (``{"seed": s}``) or a ``recovery_cases`` case (its hidden
    values, controller, scenario, start point, log length and search)."""
    import tempfile

    import yaml

    hidden = dict(unit.get("hidden") or EXAMPLE_HIDDEN)
    with tempfile.TemporaryDirectory() as d:
        log = make_example_log(Path(d) / "log.csv", hidden=hidden, seed=int(unit["seed"]),
                               policy=unit.get("policy", "mode3"), scenario=unit.get("scenario", "bench"))
        raw = load_yaml(example_spec())
        if unit.get("frames"):
            full = read_log(log)
            k = int(unit["frames"])
            write_log(log, RunLog(full.t[:k], full.x_cam[:k], full.x_m[:k], full.theta_m[:k], full.cmd[:k],
                                  None if full.x_ref is None else full.x_ref[:k]))
        raw["log"] = str(log)
        if unit.get("scenario"):
            raw["base"] = f"tasks/{unit['scenario']}.yaml"
        if unit.get("start"):
            raw["free"] = [{**f, "start": unit["start"][f["param"]]} if f["param"] in unit["start"] else f
                           for f in raw["free"]]
        raw |= unit.get("search") or {}
        spec = Path(d) / "spec.yaml"
        spec.write_text(yaml.safe_dump(raw, sort_keys=False))
        rep = json.loads((calibrate(spec, out=Path(d) / "fit", quiet=True, progress=False)
                          / "calibration.json").read_text())
    out = {"seed": int(unit["seed"]), "policy": unit.get("policy", "mode3"), "scenario": unit.get("scenario", "bench"),
           "latency": rep["latency"]["value"], "latency_true": hidden.get("sensor.latency_frames"),
           "latency_identified": rep["latency"]["identified"], "wall_seconds": rep["wall_seconds"],
           "profile_seconds": rep["profile_cost"]["seconds"], "frames": rep["frames"], "params": {}}
    for k, v in hidden.items():
        if k in rep["parameters"]:
            p = rep["parameters"][k]
            rel = p["rel_std"] if p["rel_std"] is not None else math.inf
            out["params"][k] = {"true": v, "value": p["value"], "error": p["value"] / v - 1.0, "rel_std": rel,
                                "local_rel_std": p["local_rel_std"], "identified": p["identified"],
                                "interval95": p["interval95"]}
            out[k] = out["params"][k]  # (the former flat layout, read by the benchmark's table)
    return out


# ----------------------------------------------------------------------------------------------- example
# the rig's values as a lab might find them: every one away from the default (k_frD 0.15, k_r0 1.1e-4,
# mu_F 1e-8, coupling 1, latency 0)
EXAMPLE_HIDDEN = {"contact.dynamic_friction": 0.19, "contact.rolling_k0": 1.3e-4, "fluid.drag_coefficient": 1.15e-8,
                  "drive.coupling": 0.85, "sensor.latency_frames": 2}


def make_example_log(path: str | Path, hidden: dict | None = None, seed: int = 11, policy: str = "mode3",
                     scenario: str = "bench", overwrite: bool = False) -> Path:
    """A 20 s bench run of this simulator under ``policy`` with ``hidden`` parameters (camera noise on),
    logged in the calibration format; the hidden values are written beside it (``<name>.hidden.yaml``).
    An existing file of either name (a measured log, say) is refused unless ``overwrite``."""
    import yaml

    from ..fileio import OutputExistsError

    p = Path(path)
    for f in (p, p.with_name(p.stem + ".hidden.yaml")):
        if f.is_dir():
            raise UserInputError(f"--example {f}: a folder of that name is in the way; pass a file name")
        if f.exists() and not overwrite:
            raise OutputExistsError(f"--example {p}: {f} exists (a recorded log?) and is not replaced: pass "
                                    "another file name, or --overwrite to replace it")

    from ..controllers import make_policy
    from ..envs.magnav_env import MagNavEnv
    from ..fileio import atomic_write_text
    from ..physics import plant as P

    hidden = dict(EXAMPLE_HIDDEN if hidden is None else hidden)
    plant_part = {k: v for k, v in hidden.items() if k != "sensor.latency_frames"}
    # the latency sizes the camera buffer, so it is part of the env, not of the reset's perturbation
    env = MagNavEnv(scenario=scenario, overrides={"plant.sensor.latency_frames": int(hidden.get(
        "sensor.latency_frames", 0))})
    pol = make_policy(policy, env.config)
    opts = dict(pol.reset_options() or {}) if hasattr(pol, "reset_options") else {}  # e.g. mode 3's start tilt
    if plant_part:
        opts["perturbation"] = plant_part
    obs, _ = env.reset(seed=seed, options=opts or None)
    core = env.core
    rows = []
    state, start, done = None, np.ones(1, dtype=bool), False
    while True:
        cam = float(core.observed_camera()[0, 0])
        s = core.state[0]
        t, xm, th = float(s[P.S_T]), float(s[P.S_X_M]), float(s[P.S_THETA_M])
        x_ref = float(env.layout.get(obs, "x_ref")) if "x_ref" in env.layout.names else float("nan")
        if done:
            rows.append([t, cam, xm, th, rows[-1][4], rows[-1][5], x_ref])
            break
        a, state = pol.predict(obs[None], state=state, episode_start=start)
        start[:] = False
        obs, _, term, trunc, _ = env.step(a[0])
        rows.append([t, cam, xm, th, float(core.command[0, 0]), float(core.command[0, 1]), x_ref])
        done = bool(term or trunc)
    arr = np.array(rows)
    log = RunLog(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], arr[:, 4:6], arr[:, 6])
    write_log(p, log, f"synthetic {scenario} run of magnav-gym under {policy}, episode seed {seed}; hidden "
                      f"parameters in {p.stem}.hidden.yaml")
    atomic_write_text(p.with_name(p.stem + ".hidden.yaml"),
                      "# The parameters the example log was generated with (the fit should recover them)\n"
                      + yaml.safe_dump(hidden, sort_keys=False))
    return p
