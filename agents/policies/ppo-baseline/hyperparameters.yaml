# PPO on MagNav-v0, in rl_zoo3's hyperparameter format (keyed by env id), so that both
#   magnav train --algo ppo
#   python -m rl_zoo3.train --algo ppo --env MagNav-v0 --gym-packages magnav_gym --conf-file configs/agents/ppo.yaml
# read the same file. Values are plain YAML (policy_kwargs is a mapping, never a string to eval).
MagNav-v0:
  n_envs: 8
  n_timesteps: !!float 1.0e6
  policy: MlpPolicy
  normalize: true
  n_steps: 512
  batch_size: 256
  gae_lambda: 0.95
  gamma: 0.98
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: !!float 3.0e-4
  clip_range: 0.2
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.0
