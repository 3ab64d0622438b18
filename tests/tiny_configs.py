"""Shared test fixtures: tiny training configs (the real recipes are too slow for tests)."""

PPO_YAML = """MagNav-v0:
  n_envs: 2
  n_timesteps: 256
  policy: MlpPolicy
  normalize: true
  n_steps: 64
  batch_size: 32
  n_epochs: 1
  policy_kwargs:
    net_arch: [16, 16]
"""
SAC_YAML = """MagNav-v0:
  n_envs: 2
  n_timesteps: 300
  policy: MlpPolicy
  normalize: true
  learning_starts: 100
  batch_size: 32
  buffer_size: 1000
  policy_kwargs:
    net_arch: [16, 16]
"""
