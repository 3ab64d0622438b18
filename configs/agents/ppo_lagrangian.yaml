# PPO-Lagrangian (agents/lagrangian.py) for the constrained task MagNav-LowLoad-v0: the shipped PPO's
# hyperparameters plus a Lagrange multiplier on the episode safety cost. `lagrangian` is read by
# `magnav train` only (rl_zoo3 does not know it); the rest is rl_zoo3's format.
MagNav-v0:
  env_kwargs:
    config: configs/env/train_lowload.yaml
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
  lagrangian:     # the PID multiplier of agents/lagrangian.py
    budget: 1.0   # episode cost budget of MagNav-LowLoad-v0 (registration.COST_BUDGETS)
    lr: 0.02      # k_I
    kp: 0.1       # k_P
    kd: 0.0
    error_clip: 5.0
    init: 0.0
