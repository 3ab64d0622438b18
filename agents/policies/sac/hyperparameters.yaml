# SAC on MagNav-v0, rl_zoo3 format (see ppo.yaml).
MagNav-v0:
  n_envs: 4
  n_timesteps: !!float 2.0e5
  policy: MlpPolicy
  normalize: true
  learning_rate: !!float 3.0e-4
  buffer_size: 200000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.98
  tau: 0.01
  train_freq: 4
  gradient_steps: 4
  policy_kwargs:
    net_arch: [128, 128]
