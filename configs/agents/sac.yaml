# SAC on MagNav-v0, rl_zoo3 format (see ppo.yaml). Where the time goes on this machine
# (benchmarks/bench_training.py): a gradient step costs ~20 ms whatever the width (torch's per-op overhead
# dominates these small MLPs), the batched env ~7 500 env-steps/s; so 32 envs with one gradient step per
# vector step (an update-to-data ratio of 1/32) run at ~1 100 env-steps/s, 2.4M steps in ~45 min. The
# entropy coefficient starts at 0.05 (auto-tuned from there): from 1.0, SAC's wide exploration settled on
# high-load tracking first.
MagNav-v0:
  env_kwargs:
    config: configs/env/train_general_sac.yaml
  n_envs: 32
  n_timesteps: !!float 2.4e6
  policy: MlpPolicy
  normalize: true
  learning_rate: !!float 3.0e-4
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.98
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto_0.05
  policy_kwargs:
    net_arch: [128, 128]
