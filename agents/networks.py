"""Policy networks beyond SB3's ``MlpPolicy`` that a magnav recipe may name in its ``policy:`` key.

The safe loader (``factory.WeightsPolicy``) rebuilds exactly the classes in ``POLICIES`` from a zip's
JSON and weights, so each must be constructible from plain-JSON ``policy_kwargs``."""
from __future__ import annotations

from stable_baselines3.common.policies import BaseModel, ContinuousCritic
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import create_mlp
from stable_baselines3.sac.policies import SACPolicy
from torch import nn


class LayerNormCritic(ContinuousCritic):
    """SB3's twin Q-networks with a LayerNorm after every hidden linear layer, before the activation.

    Normalised hidden features keep the Q-estimates bounded when the critic is updated often per env
    step (layer-normalised critics are what lets SAC variants such as RLPD, Ball et al. 2023, train at
    high update-to-data ratios); this project's plain critics drifted at a ratio of 1/8. Same arguments
    and state-dict layout as ``ContinuousCritic`` plus the LayerNorm parameters."""

    def __init__(self, observation_space, action_space, net_arch: list[int], features_extractor, features_dim: int,
                 activation_fn: type[nn.Module] = nn.ReLU, normalize_images: bool = True, n_critics: int = 2,
                 share_features_extractor: bool = True):
        BaseModel.__init__(self, observation_space, action_space, features_extractor=features_extractor,
                           normalize_images=normalize_images)
        self.share_features_extractor = share_features_extractor
        self.n_critics = n_critics
        self.q_networks: list[nn.Module] = []
        for idx in range(n_critics):
            q_net = nn.Sequential(*create_mlp(features_dim + get_action_dim(action_space), 1, net_arch,
                                              activation_fn, post_linear_modules=[nn.LayerNorm]))
            self.add_module(f"qf{idx}", q_net)
            self.q_networks.append(q_net)


class LayerNormSACPolicy(SACPolicy):
    """SAC's ``MlpPolicy`` with ``LayerNormCritic`` critics (and target critics); the actor is unchanged."""

    def make_critic(self, features_extractor=None) -> LayerNormCritic:
        critic_kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        return LayerNormCritic(**critic_kwargs).to(self.device)


POLICIES = {"sac": {"LayerNormSACPolicy": LayerNormSACPolicy}, "ppo": {}}
