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
``scipy.optimize.least_squares`` (trust-region reflective, within the bounds) refines the best point at
that latency, with a forward-difference Jacobian replayed as one batch. Its Jacobian gives the
covariance s^2 (J^T J)^+ and the correlations; a parameter whose standard deviation exceeds
``UNIDENTIFIED_REL`` of its value (or whose direction the data does not see at all) is reported as not
identifiable, and pairs with |correlation| > ``TRADE_OFF_CORR`` as trading off. The latency's chi-square
profile is reported; it is identified when the next best latency is worse by more than
``LATENCY_DCHI2``.

Outputs (``--out``): ``calibration.json`` (values, standard deviations, correlations, latency profile,
identifiability, optimiser records), ``report.md``, ``residuals.csv``, ``fit.png`` (measured against
simulated) and ``calibrated.yaml``, the base env config with the fitted values, which
``gym.make("MagNav-v0", config=...)`` and every command accept. ``magnav calibrate --example`` writes a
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
from .benchmark import _bar

LOG_COLUMNS = ("t", "x_cam", "x_m", "theta_m", "x_m_cmd", "theta_cmd")
OPTIONAL_COLUMNS = ("x_ref",)
UNIDENTIFIED_REL = 0.5
TRADE_OFF_CORR = 0.95
LATENCY_DCHI2 = 10.0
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


def read_log(path: str | Path) -> RunLog:
    """A log in the format of the module docstring, checked (columns, finite values, uniform time)."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"log {str(p)!r} not found")
    lines = [ln for ln in p.read_text(encoding="utf-8").splitlines() if ln.strip() and not ln.startswith("#")]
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
    path: Path | None = None


SPEC_KEYS = {"base", "log", "targets", "free", "noise", "popsize", "maxiter", "seed"}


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
    for i, f in enumerate(raw["free"] or []):
        if not isinstance(f, dict) or set(f) - {"param", "lower", "upper", "start", "log_scale"} or \
                not {"param", "lower", "upper"} <= set(f):
            raise ConfigError(f"{p}: free[{i}] = {f!r}: a mapping with param, lower, upper (optional start, "
                              "log_scale)")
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
    noise = dict(raw.get("noise") or {})
    bad = set(noise) - {"x_cam", "x_m", "theta_m"}
    if bad or not all(isinstance(v, (int, float)) and v > 0 for v in noise.values()):
        raise ConfigError(f"{p}: noise: positive levels for x_cam (m), x_m (m), theta_m (rad); got {noise}")
    ints = {}
    for k, lo in (("popsize", 4), ("maxiter", 1), ("seed", 0)):
        v = raw.get(k, getattr(CalibrationSpec, k))
        if not isinstance(v, int) or isinstance(v, bool) or v < lo:
            raise ConfigError(f"{p}: {k} = {v!r}: an integer >= {lo}")
        ints[k] = v
    spec = CalibrationSpec(str(raw["base"]), None if raw.get("log") is None else str(raw["log"]), tuple(free),
                           None if raw.get("targets") is None else str(raw["targets"]), noise, path=p, **ints)
    base_plant(spec)  # checks the parameter names and that the bounds make valid plants
    return spec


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
def calibrate(spec_path: str | Path, out: str | Path | None = None, *, quiet: bool = False,
              progress: bool = True) -> Path:
    """Fit the spec's free parameters to its log; write the outputs of the module docstring."""
    from scipy.optimize import differential_evolution, least_squares

    from ..config import versions, write_run_record
    from ..fileio import atomic_write_text, output_dir

    t0 = time.perf_counter()
    spec = load_spec(spec_path)
    if spec.targets is not None:
        return fit_metrics(spec, out, quiet=quiet, progress=progress)
    if any(f.log_scale for f in spec.free):
        raise ConfigError(f"{spec.path}: log_scale is for target-metric fits; a log fit searches linear bounds")
    log = read_log(_resolve(spec, spec.log))
    cfg = base_config(spec)
    base = base_plant(spec)
    if abs(np.diff(log.t).mean() - base.control_period) > 1e-6 * base.control_period + 1e-9:
        raise UserInputError(f"the log's frame period {np.diff(log.t).mean():.6g} s differs from the base config's "
                             f"camera period {base.control_period:.6g} s: set plant.sensor.camera_rate in the base "
                             "config to the rig's camera rate")
    outdir = output_dir(out, "calibrate")
    sigma = _noise(spec, base)
    lat_free = [f for f in spec.free if f.integer]
    # the MO's start position is fitted too, within 5 camera sigmas of the first sample
    x0_free = FreeParam(X0, float(log.x_cam[0] - 5 * sigma[0]), float(log.x_cam[0] + 5 * sigma[0]),
                        float(log.x_cam[0]))
    cont = [f for f in spec.free if not f.integer] + [x0_free]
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

    bar = _bar(spec.maxiter, "calibrate (DE generations)", progress)

    def de_objective(x_cols):  # vectorized: (n_cont, S) -> (S,)
        return chi2_all_lat(sim_of(x_cols.T)).min(axis=1)

    starts = [f.start for f in cont]
    de = differential_evolution(
        de_objective, list(zip(lo, hi)), vectorized=True, updating="deferred", popsize=spec.popsize,
        maxiter=spec.maxiter, seed=spec.seed, polish=False, tol=1e-8, init="latinhypercube",
        x0=np.array(starts) if all(s is not None for s in starts) else None,
        callback=_ticker(bar))
    if bar is not None:
        bar.close()
    profile = chi2_all_lat(sim_of(de.x))[0]
    latency = list(lat_range)[int(np.argmin(profile))]

    def resid(x):
        return residuals(sim_of(x), log, latency, sigma)[0]

    scale = hi - lo

    def jac(x):
        h = 1e-4 * scale
        pts = np.vstack([x, x + np.diag(np.where(x + h <= hi, h, -h))])
        r = residuals(sim_of(pts), log, latency, sigma)
        steps = np.where(x + h <= hi, h, -h)
        return ((r[1:] - r[0]) / steps[:, None]).T

    ls = least_squares(resid, de.x, jac=jac, bounds=(lo, hi), x_scale=scale, method="trf", xtol=1e-10, ftol=1e-10)
    x_fit = ls.x
    profile = chi2_all_lat(sim_of(x_fit))[0]
    latency = list(lat_range)[int(np.argmin(profile))]
    r_fit = resid(x_fit)
    m, nfree = r_fit.size, len(x_fit)
    chi2 = float(np.sum(r_fit ** 2))
    s2 = chi2 / max(m - nfree, 1)
    # one SVD of the Jacobian in bound-scaled units gives the covariance (pseudo-inverse) and the blind
    # directions (a singular value below 1e-6 of the largest)
    js = ls.jac * scale
    _, svs, vts = np.linalg.svd(js, full_matrices=False)
    cov = s2 * (vts.T / np.where(svs > svs[0] * 1e-10, svs ** 2, np.inf)) @ vts * np.outer(scale, scale)
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    blind = np.zeros(nfree, dtype=bool)
    for kk in range(nfree):
        if svs[kk] < 1e-6 * svs[0]:
            blind |= np.abs(vts[kk]) > 0.3
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(std, std)
    std = np.where(blind, np.inf, std)  # the data does not see it: no finite uncertainty, not a false 0
    params = {}
    for i, f in enumerate(cont):
        rel = std[i] / abs(x_fit[i]) if x_fit[i] != 0 else math.inf
        at_bound = bool(min(x_fit[i] - lo[i], hi[i] - x_fit[i]) < 1e-6 * scale[i])
        ident = "no" if blind[i] or not rel < UNIDENTIFIED_REL else ("yes" if rel < 0.1 else "weakly")
        params[f.param] = {"value": float(x_fit[i]), "std": float(std[i]), "rel_std": float(rel),
                           "lower": f.lower, "upper": f.upper, "at_bound": at_bound, "identified": ident}
    trade = [(names[i], names[j], float(corr[i, j])) for i in range(nfree) for j in range(i + 1, nfree)
             if np.isfinite(corr[i, j]) and abs(corr[i, j]) > TRADE_OFF_CORR]
    lat_info = None
    if lat_free:
        order = np.sort(profile)
        gap = float(order[1] - order[0]) if len(order) > 1 else math.inf
        lat_info = {"value": int(latency), "profile_chi2": {int(L): float(c) for L, c in zip(lat_range, profile)},
                    "next_best_dchi2": gap, "identified": "yes" if gap > LATENCY_DCHI2 else "no"}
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
                         "ls_nfev": int(ls.nfev), "replayed_plants": evals["replayed_plants"]},
           "wall_seconds": time.perf_counter() - t0, "versions": versions()}
    atomic_write_text(outdir / "calibration.json", json.dumps(_finite_json(rep), indent=2, allow_nan=False))
    atomic_write_text(outdir / "calibrated.yaml", calibrated)
    idx = np.maximum(np.arange(log.frames) - int(latency), 0)
    rows = ["t,x_cam,x_cam_sim,x_m,x_m_sim,theta_m,theta_m_sim"] + [
        f"{log.t[k]!r},{log.x_cam[k]!r},{sim['x'][0, idx[k]]!r},{log.x_m[k]!r},{sim['x_m'][0, k]!r},"
        f"{log.theta_m[k]!r},{sim['theta_m'][0, k]!r}" for k in range(log.frames)]
    atomic_write_text(outdir / "residuals.csv", "\n".join(rows) + "\n")
    _figure(outdir / "fit.png", log, sim, idx)
    md = _report_md(rep)
    atomic_write_text(outdir / "report.md", md)
    write_run_record(outdir, make_config(_yaml_load(calibrated)), {"seed": spec.seed}, {"spec": str(spec.path)})
    if not quiet:
        print(md)
        print(f"wrote {outdir}/report.md, calibration.json, calibrated.yaml, residuals.csv, fit.png")
    return outdir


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
    md = ["# magnav calibrate", "", f"Log {rep['log']} ({rep['frames']} frames), spec {rep['spec']}.", "",
          "| parameter | fitted | std | rel. std | bounds | identified |", "|---|---|---|---|---|---|"]
    for k, p in rep["parameters"].items():
        rel = f"{100 * p['rel_std']:.2f} %" if math.isfinite(p["rel_std"]) else "unbounded"
        md.append(f"| {k} | {p['value']:.6g} | {p['std']:.3g} | {rel} | "
                  f"[{p['lower']:g}, {p['upper']:g}]{' (at bound)' if p['at_bound'] else ''} | {p['identified']} |")
    lat = rep["latency"]
    if lat:
        md.append(f"| sensor.latency_frames | {lat['value']} | - | - | profiled | {lat['identified']} "
                  f"(next best chi2 +{lat['next_best_dchi2']:.3g}) |")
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
    md += ["", f"Identified: rel. std < 10 % yes, < {100 * UNIDENTIFIED_REL:.0f} % weakly, otherwise no (the data "
           "cannot pin it down; its fitted value is arbitrary within the bounds). Optimiser: "
           f"{rep['optimiser']['de_generations']} DE generations, {rep['optimiser']['ls_nfev']} least-squares "
           f"steps, {rep['optimiser']['replayed_plants']} plants replayed in {rep['wall_seconds']:.1f} s."]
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
    trials, targets per scripted mode and metric, SI units; null = not printed)."""
    from ..controllers import POLICIES
    from ..metrics import KEYS
    from .benchmark import config_root

    p = _resolve(spec, spec.targets)
    if not p.is_file() and (config_root() / spec.targets).is_file():
        p = config_root() / spec.targets
    raw = load_yaml(p)
    unknown = set(raw) - {"tolerance", "trial_seed", "settings"}
    if unknown:
        raise ConfigError(f"{p}: unknown key(s) {sorted(unknown)}; valid: tolerance, trial_seed, settings")
    tol, seed = float(raw.get("tolerance", 0.15)), raw.get("trial_seed", 7)
    if not tol > 0 or not isinstance(seed, int):
        raise ConfigError(f"{p}: tolerance > 0 and an integer trial_seed needed")
    out = []
    for name, st in (raw.get("settings") or {}).items():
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
    return out, tol, seed


def _to_value(f: FreeParam, u: np.ndarray) -> np.ndarray:
    return 10.0 ** u if f.log_scale else u


def closed_loop_metrics(setting: Setting, mode: str, candidates: list[dict], seeds: list[int]) -> dict:
    """Mean metrics of ``mode`` per candidate parameter set (a dict of plant values), every candidate on the
    same trial seeds (plants of the setting's randomisation, references, noise), all in one rollout."""
    from ..controllers import make_policy
    from .rollout import rollout

    n_c, n_t = len(candidates), len(seeds)
    lat0 = setting.config.plant.sensor.latency_frames
    lats = [int(c.get("sensor.latency_frames", lat0)) for c in candidates]
    # the camera buffer is sized for the longest latency; every trial then sets its own
    cfg = make_config(setting.config, overrides={"plant.sensor.latency_frames": max(lats)})
    extra = [{**c, "sensor.latency_frames": lat} for c, lat in zip(candidates, lats) for _ in range(n_t)]
    r = rollout(make_policy(mode, cfg), cfg, [s for _ in range(n_c) for s in seeds], perturbations=extra)
    means = {k: np.nanmean(v.reshape(n_c, n_t), axis=1) for k, v in r.metrics.items()}
    return means | {"lost": r.terminated.reshape(n_c, n_t).any(axis=1)}


def fit_metrics(spec: CalibrationSpec, out=None, *, quiet: bool = False, progress: bool = True) -> Path:
    """Fit the free parameters so that the scripted modes' mean metrics match the target file (relative
    residuals (sim / target - 1) / tolerance); the integer latency is profiled as in the log fit."""
    from scipy.optimize import differential_evolution

    from ..config import versions, write_run_record
    from ..fileio import atomic_write_text, output_dir
    from .rollout import trial_seeds

    t0 = time.perf_counter()
    settings, tol, tseed = load_targets(spec)
    cfg = base_config(spec)
    outdir = output_dir(out, "calibrate")
    lat_free = [f for f in spec.free if f.integer]
    cont = [f for f in spec.free if not f.integer]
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

    bar = _bar(spec.maxiter, "calibrate (DE generations)", progress)
    de = differential_evolution(lambda cols: simulate(cols.T)[0].min(axis=1), list(zip(lo, hi)), vectorized=True,
                                updating="deferred", popsize=spec.popsize, maxiter=spec.maxiter, seed=spec.seed,
                                polish=False, tol=1e-6, init="latinhypercube",
                                callback=_ticker(bar))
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
    values = {k: v for k, v in best.items()}
    rep = {"spec": str(spec.path), "targets": spec.targets, "tolerance": tol, "trial_seed": tseed,
           "fitted": values, "chi2": float(chi[0, li]),
           "latency_profile_chi2": {int(L): float(c) for L, c in zip(lat_range, chi[0])},
           "cells": rows, "within_tolerance": sum(r["within_tolerance"] for r in rows), "n_cells": len(rows),
           "orderings_kept": orderings, "per_latency": per_latency, "episodes": evals["episodes"],
           "de_generations": int(de.nit), "wall_seconds": time.perf_counter() - t0, "versions": versions()}
    atomic_write_text(outdir / "calibration.json", json.dumps(_finite_json(rep), indent=2, allow_nan=False))
    atomic_write_text(outdir / "calibrated.yaml", _calibrated_config(cfg, values))
    md = _metrics_md(rep)
    atomic_write_text(outdir / "report.md", md)
    write_run_record(outdir, make_config(_yaml_load(_calibrated_config(cfg, values))), {"seed": spec.seed},
                     {"spec": str(spec.path)})
    if not quiet:
        print(md)
        print(f"wrote {outdir}/report.md, calibration.json, calibrated.yaml")
    return outdir


def _orderings(detail, settings, li) -> dict:
    """Does the fit keep the paper's orderings mode3 < mode2 < mode1 (Table 5 claims) per setting and metric?"""
    out = {}
    for st in settings:
        modes = [m for m in ("mode3", "mode2", "mode1") if m in st.targets]
        if len(modes) < 3:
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
    md += ["",
           f"{rep['episodes']} closed-loop episodes, {rep['de_generations']} DE generations, {rep['wall_seconds']:.0f} s."]
    return "\n".join(md) + "\n"


# ----------------------------------------------------------------------------------------------- example
# the rig's values as a lab might find them: every one away from the default (k_frD 0.15, k_r0 1.1e-4,
# mu_F 1e-8, coupling 1, latency 0)
EXAMPLE_HIDDEN = {"contact.dynamic_friction": 0.19, "contact.rolling_k0": 1.3e-4, "fluid.drag_coefficient": 1.15e-8,
                  "drive.coupling": 0.85, "sensor.latency_frames": 2}


def make_example_log(path: str | Path, hidden: dict | None = None, seed: int = 11, policy: str = "mode3",
                     scenario: str = "bench") -> Path:
    """A 20 s bench run of this simulator under ``policy`` with ``hidden`` parameters (camera noise on),
    logged in the calibration format; the hidden values are written beside it (``<name>.hidden.yaml``)."""
    import yaml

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
    p = Path(path)
    write_log(p, log, f"synthetic {scenario} run of magnav-gym under {policy}, episode seed {seed}; hidden "
                      f"parameters in {p.stem}.hidden.yaml")
    atomic_write_text(p.with_name(p.stem + ".hidden.yaml"),
                      "# The parameters the example log was generated with (the fit should recover them)\n"
                      + yaml.safe_dump(hidden, sort_keys=False))
    return p
