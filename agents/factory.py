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

VECNORM_FILE = "vecnormalize.pkl"


def make_vec_env(n_envs: int, *, seed: int | None = 0, config=None, overrides: dict | None = None,
                 normalize: bool | dict = True, gamma: float = 0.99, norm_path: str | Path | None = None,
                 training: bool = True):
    """SB3 VecEnv of ``n_envs`` MagNav-v0 plants, optionally under ``VecNormalize``.

    ``norm_path``: load saved normalisation statistics (then ``normalize`` is implied). With
    ``training=False`` the statistics are frozen and rewards are returned raw.
    """
    from stable_baselines3.common.vec_env import VecNormalize

    from magnav_gym.envs.sb3 import MagNavSB3VecEnv

    venv = MagNavSB3VecEnv(n_envs, config, overrides=overrides, seed=seed)
    if norm_path is not None:
        path = Path(norm_path)
        if not path.is_file():
            raise FileNotFoundError(f"normalisation statistics {str(path)!r} not found (saved as {VECNORM_FILE} "
                                    "beside the model by `magnav train`)")
        venv = VecNormalize.load(str(path), venv)
        venv.training = training
        venv.norm_reward = venv.norm_reward and training
        return venv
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


def vecnormalize_path(model_path: Path) -> Path | None:
    """The statistics saved with a model: ``vecnormalize.pkl`` beside ``model.zip``, or SB3's checkpoint
    naming ``<prefix>_vecnormalize_<n>_steps.pkl`` beside ``<prefix>_<n>_steps.zip``."""
    import re

    beside = model_path.with_name(VECNORM_FILE)
    if beside.is_file():
        return beside
    m = re.fullmatch(r"(.*)_(\d+)_steps", model_path.stem)
    if m:
        ck = model_path.with_name(f"{m.group(1)}_vecnormalize_{m.group(2)}_steps.pkl")
        if ck.is_file():
            return ck
    return None


def load_agent(path: str | Path) -> NormalizedPolicy:
    """A PPO or SAC ``.zip`` (and ``vecnormalize.pkl`` beside it, if present) as a policy."""
    import pickle

    from stable_baselines3 import PPO, SAC

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"policy file {str(path)!r} not found")
    errors = []
    model = None
    for cls in (PPO, SAC):
        try:
            model = cls.load(path, device="cpu")
            break
        except Exception as exc:  # noqa: BLE001 - try the next algorithm, report all if none fits
            errors.append(f"{cls.__name__}: {exc}")
    if model is None:
        raise ValueError(f"{path} is not a PPO or SAC model: " + "; ".join(errors))
    norm = vecnormalize_path(path)
    if norm is not None:
        with open(norm, "rb") as fh:
            vn = pickle.load(fh)
        return NormalizedPolicy(model, vn.obs_rms if vn.norm_obs else None, vn.clip_obs, vn.epsilon)
    return NormalizedPolicy(model)
