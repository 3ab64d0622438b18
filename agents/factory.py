"""One env factory for training and evaluation of the learned agents.

Training runs on the batched plant (``MagNavSB3VecEnv``: N plants stepped by one compiled call), wrapped
in SB3's ``VecNormalize`` when the hyperparameters say ``normalize``. Evaluation uses the same factory with
``training=False``: observation statistics frozen and loaded from the file saved beside the model, rewards
not normalised. ``NormalizedPolicy`` applies those statistics inside ``predict`` so a learned agent is a
drop-in policy for ``magnav evaluate`` and ``experiments.rollout`` (the same protocol as the scripted
modes).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from magnav_gym.params import UserInputError

VECNORM_FILE = "vecnormalize.json"  # plain JSON (``save_normalization``); never a pickle


def make_vec_env(n_envs: int, *, seed: int | None = 0, config=None, overrides: dict | None = None,
                 normalize: bool | dict = True, gamma: float = 0.99, norm_path: str | Path | None = None,
                 training: bool = True, lagrangian=None):
    """SB3 VecEnv of ``n_envs`` MagNav-v0 plants, optionally under ``VecNormalize``.

    ``norm_path``: load saved normalisation statistics (then ``normalize`` is implied). With
    ``training=False`` the statistics are frozen and rewards are returned raw. ``lagrangian``
    (``lagrangian.LagrangianParams``): train on the Lagrangian reward (under the normalisation).
    """
    from stable_baselines3.common.vec_env import VecNormalize

    from magnav_gym.envs.sb3 import MagNavSB3VecEnv

    venv = MagNavSB3VecEnv(n_envs, config, overrides=overrides, seed=seed)
    if lagrangian is not None:
        from .lagrangian import LagrangianReward

        venv = LagrangianReward(venv, lagrangian)
    if norm_path is not None:
        path = Path(norm_path)
        if not path.is_file():
            raise FileNotFoundError(f"normalisation statistics {str(path)!r} not found (saved as {VECNORM_FILE} "
                                    "beside the model by `magnav train`)")
        return restore_vecnormalize(venv, path, training)
    if normalize:
        kwargs = dict(normalize) if isinstance(normalize, dict) else {}
        kwargs.setdefault("gamma", gamma)
        venv = VecNormalize(venv, training=training, norm_reward=training and kwargs.pop("norm_reward", True),
                            **kwargs)
    return venv


class NormalizedPolicy:
    """A trained SB3 model plus its frozen observation statistics, with the ``predict`` protocol."""

    def __init__(self, model, obs_rms=None, clip_obs: float = 10.0, epsilon: float = 1e-8):
        self.model = model
        self.policy = getattr(model, "policy", model)
        self.obs_rms = obs_rms
        self.clip_obs = clip_obs
        self.epsilon = epsilon
        self.observation_space = model.observation_space
        self.action_space = model.action_space

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        if self.obs_rms is None:
            return obs
        o = (np.asarray(obs, dtype=np.float64) - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon)
        return np.clip(o, -self.clip_obs, self.clip_obs).astype(np.float32)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        return self.model.predict(self.normalize(observation), state=state, episode_start=episode_start,
                                  deterministic=deterministic)


def save_normalization(venv, path: str | Path) -> Path:
    """The observation statistics of a ``VecNormalize`` as plain JSON (mean, var, count, clip, epsilon), so
    that loading them never runs code (``VecNormalize.save`` pickles the whole wrapper)."""
    import json

    from magnav_gym.fileio import atomic_write_text

    rms, ret = venv.obs_rms, venv.ret_rms
    data = {"format": "magnav-vecnormalize-1", "norm_obs": bool(venv.norm_obs), "clip_obs": float(venv.clip_obs),
            "epsilon": float(venv.epsilon), "count": float(rms.count), "mean": np.asarray(rms.mean).tolist(),
            "var": np.asarray(rms.var).tolist(),
            # the rest only matters to continue training (``restore_vecnormalize``)
            "norm_reward": bool(venv.norm_reward), "clip_reward": float(venv.clip_reward), "gamma": float(venv.gamma),
            "ret_count": float(ret.count), "ret_mean": float(np.asarray(ret.mean)), "ret_var": float(np.asarray(ret.var))}
    return atomic_write_text(path, json.dumps(data))


def restore_vecnormalize(venv, path: str | Path, training: bool = True):
    """A ``VecNormalize`` around ``venv`` with the statistics of ``save_normalization``'s JSON (no pickle)."""
    import json

    from stable_baselines3.common.vec_env import VecNormalize

    load_normalization(path, int(np.prod(venv.observation_space.shape)))  # validates the observation part
    d = json.loads(Path(path).read_text(encoding="utf-8"))
    try:  # what only training reads: the reward normalisation's running statistics
        num = {k: float(d[k]) for k in ("clip_reward", "gamma", "ret_count", "ret_mean", "ret_var", "count")}
        flags = {k: d[k] for k in ("norm_obs", "norm_reward")}
    except (KeyError, TypeError, ValueError) as exc:
        raise UserInputError(f"{path}: not a valid normalisation file for training on ({exc!r} missing or not a "
                             "number); restore the vecnormalize.json of the checkpoint, or train without --resume") \
            from None
    bad = [f"{k} = {v!r}" for k, v in num.items() if not np.isfinite(v)] + \
        [f"{k} = {num[k]!r} (needs > 0)" for k in ("clip_reward", "ret_count", "count") if not num[k] > 0] + \
        [f"ret_var = {num['ret_var']!r} (needs >= 0)"] * (num["ret_var"] < 0) + \
        [f"gamma = {num['gamma']!r} (needs 0 < gamma <= 1)"] * (not 0 < num["gamma"] <= 1) + \
        [f"{k} = {v!r} (needs true or false)" for k, v in flags.items() if not isinstance(v, bool)]
    if bad:
        raise UserInputError(f"{path}: invalid normalisation statistics for training on: {'; '.join(bad)}; restore "
                             "the vecnormalize.json of the checkpoint, or train without --resume")
    vn = VecNormalize(venv, training=training, norm_obs=d["norm_obs"], norm_reward=d["norm_reward"] and training,
                      clip_obs=d["clip_obs"], clip_reward=d["clip_reward"], gamma=d["gamma"], epsilon=d["epsilon"])
    vn.obs_rms.mean, vn.obs_rms.var, vn.obs_rms.count = (np.asarray(d["mean"]), np.asarray(d["var"]), d["count"])
    vn.ret_rms.mean, vn.ret_rms.var, vn.ret_rms.count = (np.float64(d["ret_mean"]), np.float64(d["ret_var"]),
                                                          d["ret_count"])
    return vn


class _Stats:
    def __init__(self, mean, var):
        self.mean, self.var = np.asarray(mean, dtype=np.float64), np.asarray(var, dtype=np.float64)


def load_normalization(path: str | Path, n_obs: int | None = None) -> tuple[_Stats | None, float, float]:
    """(obs statistics or None, clip_obs, epsilon) from ``save_normalization``'s JSON, checked: finite means,
    finite non-negative variances of one shape (``n_obs`` entries when given), clip_obs and epsilon finite and
    positive. Anything else is refused with the file's name (statistics that do not belong to the model would
    feed it observations it never saw)."""
    import json

    p = Path(path)
    fix = "restore the vecnormalize.json that `magnav train` wrote with this model (or train it again)"
    try:
        if p.stat().st_size > MAX_STATS_BYTES:
            raise UserInputError(f"{p.stat().st_size} bytes, more than the {MAX_STATS_BYTES} statistics may have")
        d = json.loads(p.read_text(encoding="utf-8"))
        if not isinstance(d, dict):
            raise UserInputError(f"a JSON {type(d).__name__}, not an object")
        if d.get("format") != "magnav-vecnormalize-1":
            raise UserInputError(f"unknown format {d.get('format')!r}")
        clip, eps = float(d["clip_obs"]), float(d["epsilon"])
        stats = _Stats(d["mean"], d["var"]) if d["norm_obs"] else None
    except (OSError, ValueError, KeyError, TypeError, RecursionError) as exc:
        raise UserInputError(f"{p}: not a valid normalisation file ({exc}); {fix}") from None
    check_statistics(p, stats, clip, eps, n_obs, fix)
    return stats, clip, eps


def check_statistics(p: Path, stats, clip, eps, n_obs: int | None, fix: str) -> None:
    """Observation statistics fit to use: finite means, finite non-negative variances of one 1-D shape
    (``n_obs`` entries when given), clip_obs and epsilon finite and positive (a negative variance made the
    policy's first step fail inside torch; a wrong shape feeds it observations it never saw)."""
    problem = None
    if not (np.isfinite(clip) and clip > 0):
        problem = f"clip_obs is {clip!r} (needs a finite value > 0)"
    elif not (np.isfinite(eps) and eps > 0):
        problem = f"epsilon is {eps!r} (needs a finite value > 0)"
    elif stats is not None:
        if stats.mean.ndim != 1 or stats.mean.shape != stats.var.shape:
            problem = f"mean and var have shapes {stats.mean.shape} and {stats.var.shape} (need one 1-D shape)"
        elif not (np.all(np.isfinite(stats.mean)) and np.all(np.isfinite(stats.var))):
            problem = "mean or var has non-finite entries"
        elif np.any(stats.var < 0):
            problem = f"var has negative entries ({float(stats.var.min())!r})"
        elif n_obs is not None and stats.mean.shape != (n_obs,):
            problem = f"statistics of {stats.mean.shape[0]} observations, but the model takes {n_obs}"
    if problem:
        raise UserInputError(f"{p}: invalid normalisation statistics: {problem}; {fix}")


def vecnormalize_path(model_path: Path, suffix: str = ".json") -> Path | None:
    """The statistics saved with a model: ``vecnormalize.json`` (or ``.pkl``) beside ``model.zip``, or SB3's
    checkpoint naming ``<prefix>_vecnormalize_<n>_steps`` beside ``<prefix>_<n>_steps.zip``."""
    import re

    beside = model_path.with_name("vecnormalize" + suffix)
    if beside.is_file():
        return beside
    zoo = model_path.parent / model_path.stem / ("vecnormalize" + suffix)  # rl_zoo3: <run>/<env id>/
    if zoo.is_file():
        return zoo
    m = re.fullmatch(r"(.*)_(\d+)_steps", model_path.stem)
    if m:
        ck = model_path.with_name(f"{m.group(1)}_vecnormalize_{m.group(2)}_steps{suffix}")
        if ck.is_file():
            return ck
    return None


class UnsafeFileError(UserInputError):
    """A policy file needs code execution (pickle) to load; refused unless the caller opts in."""


def _own_policy_class(record: dict):
    """``(algo, class)`` of the ``magnav_agents.networks`` class a zip's ``policy_class`` record names, or None.

    SB3 records a class by its module and its own attributes' reprs (e.g. ``"<function
    LayerNormSACPolicy.make_critic at 0x..>"``), not by name, so the name is read from those reprs and
    only a class listed in ``networks.POLICIES`` is accepted."""
    from .networks import POLICIES

    names = {str(v).split()[1].split(".")[0] for v in record.values()
             if isinstance(v, str) and v.startswith("<function ") and "." in v.split()[1]}
    found = [(algo, cls) for algo, classes in POLICIES.items() for name, cls in classes.items() if name in names]
    return found[0] if len(found) == 1 else None


# What a policy file may ask this process to allocate. A model zip's JSON ("data"; the project's are ~20 kB)
# and its policy.pth (the shipped ones are < 1 MB) are bounded before they are inflated. The network its
# policy_kwargs describe is bounded by the file's own weights: at least as many numbers in policy.pth as the
# network's weight matrices hold (``check_architecture``), each a float tensor, so building it costs at most
# about what reading the weights did (<= 1 GiB of float32); widths <= 2^16 and <= 64 layers bound the biases
# and one forward pass's activations (<= 64 x 2^16 floats = 16 MiB per observation). The reason: a few bytes of
# JSON ("net_arch": [2**40]) asked torch for 16 TB.
MAX_DATA_BYTES = 16 * 2**20
MAX_WEIGHTS_BYTES = 2**30
MAX_LAYERS, MAX_WIDTH, MAX_HEADS = 64, 2**16, 4096
# Opening a zip reads its whole directory, one record per entry: an SB3 model has 6 entries, so more are refused
# from the end record, before the directory is read. Its policy.pth is itself a torch zip (~20 entries, one per
# tensor): the sizes its entries declare are summed and bounded before torch inflates them.
MAX_ZIP_ENTRIES = 64
MAX_STATS_BYTES = 16 * 2**20  # a vecnormalize.json (the project's: ~1 kB)


def _zip_entries(path: Path) -> int | None:
    """The entry count of a zip file's end-of-central-directory record (None: no record, or a ZIP64 one)."""
    with open(path, "rb") as fh:
        fh.seek(0, 2)
        fh.seek(max(0, fh.tell() - 22 - 65535))  # the record (22 bytes) and its comment (< 64 kB) end the file
        return _zip_entries_of_bytes(fh.read())


def _check_torch_zip(path: Path, weights: bytes) -> None:
    """policy.pth is a torch zip whose entries together inflate to at most ``MAX_WEIGHTS_BYTES``."""
    import io
    import zipfile

    try:
        if _zip_entries_of_bytes(weights) is None:  # < 65535 entries (a ZIP64 directory could list billions)
            raise zipfile.BadZipFile("no zip end record, or a ZIP64 one")
        total = sum(i.file_size for i in zipfile.ZipFile(io.BytesIO(weights)).infolist())
    except zipfile.BadZipFile as exc:
        raise UserInputError(f"{path}: its policy.pth is not a torch weights file ({exc}); the file is damaged") \
            from None
    if total > MAX_WEIGHTS_BYTES:
        raise UserInputError(f"{path}: its policy.pth declares {total} bytes of tensors (at most {MAX_WEIGHTS_BYTES} "
                             "for a policy of this project); not loaded")


def _zip_entries_of_bytes(blob: bytes) -> int | None:
    """The entry count of the end record within the last 64 kB of ``blob`` (None: none, or ZIP64)."""
    import struct

    at = blob.rfind(b"PK\x05\x06", max(0, len(blob) - 22 - 65535))
    if at < 0 or len(blob) < at + 22:
        return None
    entries = struct.unpack("<H", blob[at + 10: at + 12])[0]
    return None if entries == 0xFFFF else entries


def _layer_lists(net_arch) -> dict[str, list]:
    """SB3's net_arch forms: a list of widths (the same for actor and critic) or {pi: [...], vf|qf: [...]}."""
    if isinstance(net_arch, list):
        return {"pi": net_arch, "q": net_arch}
    if isinstance(net_arch, dict) and net_arch and set(net_arch) <= {"pi", "vf", "qf"}:
        return {("q" if k in ("vf", "qf") else k): v for k, v in net_arch.items()}
    raise ValueError(f"net_arch {net_arch!r} is neither a list of layer widths nor a mapping {{pi, vf|qf}}")


def check_architecture(path: Path, algo: str, kwargs: dict, n_obs: int, n_act: int, n_weights: int) -> None:
    """Refuse, before anything is built, a ``policy_kwargs`` that asks for more than the file holds: layer
    widths must be positive integers (bounded), and the parameters the network would have at least (its
    weight matrices, without biases) must not exceed the ``n_weights`` numbers of the file's own weights, so a
    few bytes of JSON cannot make this process allocate gigabytes."""
    def count(name, v, most):
        if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= most:
            raise ValueError(f"{name} = {v!r} (needs an integer in 1..{most})")
        return v

    try:
        lists = _layer_lists(kwargs.get("net_arch", []))
        ppo = algo == "ppo"  # one value net on the observation; SAC/TQC: n_critics Q-nets (and targets) on (obs, act)
        copies = 1 if ppo else 2 * count("n_critics", kwargs.get("n_critics", 2), 64)
        quantiles = count("n_quantiles", kwargs.get("n_quantiles", 1), MAX_HEADS)
        least = 0
        for key, widths in lists.items():
            if not isinstance(widths, list) or len(widths) > MAX_LAYERS:
                raise ValueError(f"net_arch {key}: {widths!r} (needs a list of at most {MAX_LAYERS} widths)")
            q = key == "q"
            dims = [n_obs + (n_act if q and not ppo else 0)] + [count("a net_arch width", w, MAX_WIDTH) for w in widths]
            weights = sum(a * b for a, b in zip(dims, dims[1:])) + dims[-1] * (quantiles if q else 1)
            least += (copies if q else 1) * weights
    except ValueError as exc:
        raise UserInputError(f"{path}: policy_kwargs refused: {exc}") from None
    if least > n_weights:
        raise UserInputError(f"{path}: policy_kwargs {kwargs} describe a network of at least {least} parameters, "
                             f"more than the {n_weights} its weights hold: the file is damaged or was edited")


class WeightsPolicy:
    """An SB3 PPO, SAC or TQC (sb3-contrib) policy network rebuilt from a model zip without unpickling anything: the
    architecture from the zip's plain-JSON ``policy_kwargs``, the weights through
    ``torch.load(..., weights_only=True)``, the spaces from the env the policy is used in."""

    def __init__(self, zip_path: str | Path, observation_space, action_space):
        import io
        import json
        import zipfile

        import torch

        path = Path(zip_path)
        try:
            entries = _zip_entries(path)
            if entries is None or entries > MAX_ZIP_ENTRIES:
                raise zipfile.BadZipFile(f"{'no zip end record' if entries is None else f'{entries} entries'}; an "
                                         f"SB3 model has 6, at most {MAX_ZIP_ENTRIES} are read")
            with zipfile.ZipFile(path) as zf:
                for name, most in (("data", MAX_DATA_BYTES), ("policy.pth", MAX_WEIGHTS_BYTES)):
                    if zf.getinfo(name).file_size > most:  # checked before anything is inflated
                        raise UserInputError(f"{path}: its {name} inflates to {zf.getinfo(name).file_size} bytes "
                                             f"(at most {most} for a policy of this project); not loaded")
                data = json.loads(zf.read("data"))
                weights = zf.read("policy.pth")
            if not isinstance(data, dict):
                raise ValueError(f"its data is a JSON {type(data).__name__}, not an object")
        except (OSError, KeyError, ValueError, RecursionError, zipfile.BadZipFile) as exc:
            if isinstance(exc, UserInputError):
                raise
            raise UserInputError(f"{path}: not a readable Stable-Baselines3 model ({exc})") from None
        module = str((data.get("policy_class") or {}).get("__module__", ""))
        if module.startswith("stable_baselines3.sac"):
            from stable_baselines3.sac.policies import SACPolicy as cls
            self.algo = "sac"
        elif module.startswith("sb3_contrib.tqc"):
            from sb3_contrib.tqc.policies import TQCPolicy as cls
            self.algo = "tqc"
        elif module == "magnav_agents.networks" and (own := _own_policy_class(data["policy_class"])) is not None:
            self.algo, cls = own
        elif module == "stable_baselines3.common.policies" and "n_epochs" in data:
            from stable_baselines3.common.policies import ActorCriticPolicy as cls
            self.algo = "ppo"
        else:
            raise UnsafeFileError(f"{path}: policy class from {module or 'an unknown module'} is not a PPO, SAC or "
                                  "TQC MlpPolicy nor a magnav_agents.networks policy; load it with allow_pickle=True (--allow-pickle) if you trust the file")
        kwargs = data.get("policy_kwargs") or {}
        if not isinstance(kwargs, dict) or ":serialized:" in kwargs or \
                any(isinstance(v, dict) and ":serialized:" in v for v in kwargs.values()):
            raise UnsafeFileError(f"{path}: policy_kwargs are pickled (custom classes); load it with "
                                  "allow_pickle=True (--allow-pickle) if you trust the file")
        try:
            want = tuple(int(v) for v in (data.get("observation_space") or {}).get("_shape", ()))
        except (TypeError, ValueError, AttributeError):
            raise UserInputError(f"{path}: its observation_space record is not a shape; the file is damaged or was "
                                 "edited") from None
        if want != tuple(observation_space.shape):
            raise UserInputError(f"{path}: the policy takes observations of shape {want}, the env gives "
                             f"{tuple(observation_space.shape)}: evaluate it in the env it was trained in")
        if self.algo == "ppo" and "use_sde" not in kwargs:  # PPO passes gSDE as its own argument, SAC in the kwargs
            kwargs = {**kwargs, "use_sde": bool(data.get("use_sde", False))}
        import pickle

        _check_torch_zip(path, weights)
        try:
            state = torch.load(io.BytesIO(weights), map_location="cpu", weights_only=True)  # no pickled object
        except pickle.UnpicklingError as exc:
            if "global" in str(exc).lower():  # torch names the class it refused to construct
                raise UnsafeFileError(f"{path}: its policy.pth holds Python objects, not only tensors (refused by "
                                      "torch.load(weights_only=True)); load it with allow_pickle=True (--allow-pickle) "
                                      "if you trust the file") from None
            raise UserInputError(f"{path}: its policy.pth is not readable weights (not a torch file); the file is "
                                 "damaged") from None
        except (RuntimeError, EOFError, ValueError) as exc:
            raise UserInputError(f"{path}: its policy.pth is not readable weights ({str(exc).splitlines()[0][:120]}); "
                                 "the file is damaged") from None
        if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
            raise UserInputError(f"{path}: its policy.pth is not a state dict of tensors; the file is damaged")
        for name, v in state.items():  # a NaN or inf weight (e.g. log_std) fails inside torch at the first step
            what = "not a float tensor" if not v.is_floating_point() else None
            if what is None and not bool(torch.isfinite(v).all()):
                what = "not finite"
            if what:
                raise UserInputError(f"{path}: its weight {name!r} is {what}; the file is damaged or was edited")
        check_architecture(path, self.algo, kwargs, int(np.prod(observation_space.shape)),
                           int(np.prod(action_space.shape)), sum(int(v.numel()) for v in state.values()))
        try:
            self.policy = cls(observation_space, action_space, lambda _: 0.0, **kwargs)
        except (TypeError, ValueError, KeyError, AssertionError) as exc:
            raise UserInputError(f"{path}: its policy_kwargs {kwargs} do not build a {self.algo.upper()} policy "
                                 f"({exc}); it is not a model of `magnav train`") from None
        try:
            self.policy.load_state_dict(state)
        except RuntimeError as exc:
            raise UserInputError(f"{path}: its weights do not fit the network its policy_kwargs describe "
                                 f"({str(exc).splitlines()[0]}); the file is damaged or was edited") from None
        self.policy.set_training_mode(False)
        if kwargs.get("use_sde"):  # gSDE: its noise matrix is sampled, not saved; only stochastic actions use it
            (self.policy if self.algo == "ppo" else self.policy.actor).reset_noise()
        self.observation_space, self.action_space = observation_space, action_space

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        return self.policy.predict(observation, state=state, episode_start=episode_start,
                                   deterministic=deterministic)


def load_agent(path: str | Path, config=None, *, allow_pickle: bool = False) -> NormalizedPolicy:
    """A PPO, SAC or TQC ``.zip`` and the normalisation statistics beside it, as a policy.

    By default nothing in the files is executed: the network is rebuilt from the zip's JSON and weights
    (``WeightsPolicy``) and the statistics are read from ``vecnormalize.json``. ``config`` is the env the
    policy runs in (its spaces; default: the env config beside the model). ``allow_pickle=True`` loads
    with SB3's ``load`` (cloudpickle) and reads a ``vecnormalize.pkl``: a crafted file can run any code, so
    only use it for files you trust.

    The one gate every caller passes (evaluate, benchmark, the work units, ship): a policy runs only in the
    interface it was trained with. The record of its training env (``env.yaml``, ``run.yaml`` or rl_zoo3's
    ``config.yml``) must be beside it and ``config``'s action and observation must equal that env's; a policy
    trained under normalisation needs its statistics, and they must be valid for its observations."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"policy file {str(path)!r} not found")
    trained = trained_interface(path)
    if config is None:
        config = trained
    else:
        check_interface(path, trained, config)
    from magnav_gym.envs.spaces import ObservationLayout, action_space

    obs_space = ObservationLayout(config.observation).space()
    stats = _statistics(path, int(np.prod(obs_space.shape)), allow_pickle)  # checked before anything is built
    if allow_pickle:
        return _load_pickled(path)
    return NormalizedPolicy(WeightsPolicy(path, obs_space, action_space()), *stats)


TRAINING_RECORDS = ("env.yaml", "run.yaml")  # beside model.zip: the env it was trained in (ship / magnav train)


def _zoo_config(path: Path) -> Path:
    return path.parent / path.stem / "config.yml"  # an rl_zoo3 run: <run>/<env id>.zip, <run>/<env id>/config.yml


def trained_interface(path: Path):
    """The env ``path`` (a model zip) was trained in, from the record beside it; a clear error without one
    (never a guess: a policy evaluated in another interface gives wrong numbers without failing)."""
    from magnav_gym.experiments.benchmark import learned_interface

    if not any((path.parent / f).is_file() for f in TRAINING_RECORDS) and not _zoo_config(path).is_file():
        raise FileNotFoundError(
            f"{path.parent}: no env.yaml or run.yaml beside {path.name}, so the env it was trained in (its "
            f"observations and actions) is unknown: copy back the run.yaml that `magnav train` wrote beside it "
            "(or an env.yaml holding the training env config)")
    return learned_interface(path)


def check_interface(path: Path, trained, config) -> None:
    """``config`` must give the policy the action mapping and the observation layout it was trained with."""
    from magnav_gym.config import to_dict

    for part in ("action", "observation"):
        want, have = getattr(trained, part), getattr(config, part)
        if want != have:
            raise UserInputError(f"{path} was trained with {part} = {to_dict(want)}, but the evaluation env has "
                                 f"{part} = {to_dict(have)}: evaluate it with a --config that matches the env "
                                 f"record beside it ({' or '.join(TRAINING_RECORDS)})")


def trained_normalized(path: Path) -> bool | None:
    """Whether the model was trained under ``VecNormalize`` observation statistics, from its training record
    (``train.json`` / ``run.yaml`` of ``magnav train``, rl_zoo3's ``config.yml``); None if no record says."""
    import json

    import yaml

    folder = path.parent
    try:
        if (folder / "train.json").is_file():
            hp = json.loads((folder / "train.json").read_text()).get("hyperparameters") or {}
            if "normalize" in hp:
                return bool(hp["normalize"])
        if (folder / "run.yaml").is_file():
            hp = ((yaml.safe_load((folder / "run.yaml").read_text()) or {}).get("train") or {}).get(
                "hyperparameters") or {}
            if "normalize" in hp:
                return bool(hp["normalize"])
    except (OSError, ValueError, yaml.YAMLError, AttributeError):
        return None
    if _zoo_config(path).is_file():
        from magnav_gym.experiments.benchmark import _zoo_hyperparams

        norm = _zoo_hyperparams(_zoo_config(path)).get("normalize", False)
        return norm not in (False, None, "False", "false")
    return None


def _with_statistics(model, path: Path, allow_pickle: bool) -> NormalizedPolicy:
    """The model with the observation statistics saved beside it: JSON, or (only with allow_pickle) a pickle."""
    return NormalizedPolicy(model, *_statistics(path, int(np.prod(model.observation_space.shape)), allow_pickle))


def _statistics(path: Path, n_obs: int, allow_pickle: bool) -> tuple:
    """(obs statistics or None, clip_obs, epsilon) saved beside the model ``path``, checked for ``n_obs``
    observations: ``vecnormalize.json``, or (only with allow_pickle) a ``vecnormalize.pkl``."""
    norm = vecnormalize_path(path, ".json")
    if norm is not None:
        return load_normalization(norm, n_obs)
    pkl = vecnormalize_path(path, ".pkl")
    if pkl is None:
        if trained_normalized(path):
            raise FileNotFoundError(
                f"{path.parent / VECNORM_FILE} not found: {path.name} was trained under observation normalisation "
                "(its training record says so), and without its statistics it would act on observations it never "
                f"saw; copy back the {VECNORM_FILE} that `magnav train` wrote beside it")
        return None, 10.0, 1e-8
    if not allow_pickle:
        raise UnsafeFileError(f"{pkl} holds the observation statistics as a pickle, which can run code when "
                              f"loaded; if you trust it, convert it once with `python -m magnav_agents.factory {pkl}` "
                              "(writes vecnormalize.json beside it), or pass --allow-pickle")
    import pickle

    with open(pkl, "rb") as fh:
        vn = pickle.load(fh)  # noqa: S301 - the caller opted in (allow_pickle)
    try:
        stats = _Stats(vn.obs_rms.mean, vn.obs_rms.var) if vn.norm_obs else None
        clip, eps = float(vn.clip_obs), float(vn.epsilon)
    except (AttributeError, TypeError, ValueError) as exc:
        raise UserInputError(f"{pkl}: not a VecNormalize ({exc})") from None
    check_statistics(pkl, stats, clip, eps, n_obs, "restore the statistics saved with this model")
    return stats, clip, eps


def _load_pickled(path: Path) -> NormalizedPolicy:
    from .train import _algos

    errors = []
    model = None
    for name, cls in _algos().items():
        try:
            model = cls.load(path, device="cpu")
            break
        except Exception as exc:  # noqa: BLE001 - try the next algorithm, report all if none fits
            errors.append(f"{name.upper()}: {exc}")
    if model is None:
        raise UserInputError(f"{path} is not a {', '.join(a.upper() for a in _algos())} model: " + "; ".join(errors))
    return _with_statistics(model, path, allow_pickle=True)


def convert_pickle(pkl: str | Path) -> Path:
    """Convert a trusted SB3 ``vecnormalize*.pkl`` into the JSON beside it (this unpickles the file)."""
    import pickle

    p = Path(pkl)
    with open(p, "rb") as fh:
        vn = pickle.load(fh)  # noqa: S301 - explicit conversion of a file the user trusts
    return save_normalization(vn, p.with_suffix(".json"))


if __name__ == "__main__":
    import sys

    if len(sys.argv) != 2 or not sys.argv[1].endswith(".pkl"):
        sys.exit("usage: python -m magnav_agents.factory PATH/vecnormalize.pkl   (unpickles it: trusted files only)")
    print(convert_pickle(sys.argv[1]))
