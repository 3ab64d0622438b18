# SAC on MagNav-v0, rl_zoo3 format (see ppo.yaml); the shipped `sac` (agents/policies/sac/README.md).
# Where the time goes on this machine (benchmarks/bench_training.py): a gradient step costs 11-43 ms
# whatever the width (torch's per-op overhead on these small MLPs; the machine's load varies it) and the
# batched env is far cheaper, so the update-to-data ratio sets the speed: 32 envs with one gradient step
# per vector step (a ratio of 1/32) ran at 1 290-1 390 env-steps/s, 2M steps in 24-26 min per seed (two
# seeds at a time, one core each). The entropy coefficient starts at 0.05 (auto-tuned from there): from
# 1.0, SAC's wide exploration settled on high-load tracking first.
# Probes since (3M steps, target entropy -4/-6, raw rewards, w_N 7.5, 256x256, ratios 1/16 and 1/8, a
# linearly decaying learning rate; then, on two seeds each, batch 1024, gSDE, gamma 0.95, 3-step returns,
# a fixed reward scale, a 200k buffer and checkpoint averaging; then layer-normalised critics,
# `policy: LayerNormSACPolicy`, at a ratio of 1/16; then TQC, tqc.yaml, and CrossQ) did not
# lift Er against mode 3 (agents/policies/sac/README.md), so these values stand. What did lift it was
# the reward, in the env file: a tracking term linear in the frame's RMS error (tracking_power 1), then a
# normal-force weight of 20 (with w_N 10 SAC pushed with the tilt, which fell short on the robustness task).
MagNav-v0:
  env_kwargs:
    config: configs/env/train_general_sac.yaml
  n_envs: 32
  n_timesteps: !!float 2.0e6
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
