# PPO on MagNav-v0, in rl_zoo3's hyperparameter format (keyed by env id), so that both
#   magnav train --algo ppo
#   python -m rl_zoo3.train --algo ppo --env MagNav-v0 --gym-packages magnav_gym --conf-file configs/agents/ppo.yaml
# read the same file. Values are plain YAML (policy_kwargs is a mapping, never a string to eval).
# 32 batched envs and large minibatches: on this 2-core machine PPO runs at ~3 400 env-steps/s beside a
# second training and ~5 000 alone (8 envs with minibatches of 256 ran at ~1 700).
MagNav-v0:
  env_kwargs:  # the env of the shipped policies, for magnav train (without --env-config) and rl_zoo3 alike
    config: configs/env/train_general.yaml
  n_envs: 32
  n_timesteps: !!float 4.0e6
  policy: MlpPolicy
  normalize: true
  n_steps: 256
  batch_size: 2048
  gae_lambda: 0.95
  gamma: 0.98
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: !!float 3.0e-4
  clip_range: 0.2
  policy_kwargs:
    net_arch: [128, 128]
    log_std_init: -1.0
