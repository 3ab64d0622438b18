# TQC (sb3-contrib: SAC with distributional critics, Kuznetsov et al. 2020) on MagNav-v0, rl_zoo3 format:
# `magnav train --algo tqc` or `python -m rl_zoo3.train --algo tqc ...`. Not shipped. It is the shipped
# SAC recipe (sac.yaml: same env, 32 envs, ratio 1/32, batch, rates, entropy start) with TQC's critics
# at their defaults: 2 critics x 25 quantiles, the top 2 quantiles per critic dropped from the target.
# The probe (agents/policies/sac/README.md, "Fourth round"), seeds 0 and 1: it did not lift Er against
# mode 3 (probability of improvement 0.585 and 0.764, against 0.810 for sac's five seeds on the same
# trials) and ran 4-5x slower than SAC (614-679 env-steps/s against 2 936-2 995 on that VM, two at a
# time and beside another job for the first 22 min: 49-54 min per seed, over sac's 45 min budget).
# That probe ran in the env of the time (the quadratic tracking term, w_N 10); the env file has
# changed since with the SAC recipe (linear tracking, w_N 20), so this file now trains TQC in that one.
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
  top_quantiles_to_drop_per_net: 2
  policy_kwargs:
    net_arch: [128, 128]
    n_quantiles: 25
    n_critics: 2
