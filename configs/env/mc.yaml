# MagNav-v0 default: Profile P, the paper's Table 1 Monte Carlo setting (A = 18 mm, f = 0.25 Hz, T = 12 s),
# Table 1 perturbations (sigma = 0.1) plus k_r0. Every key is optional; unknown keys are errors.
profile: P
scenario: mc
randomization:
  enabled: true
reward:
  tracking_weight: 1.0
  error_scale: 1.0e-3     # m
  normal_weight: 0.5
  normal_scale: 1.0e-6    # N
  action_rate_weight: 0.1
  normal_limit: 3.0e-6    # N, paper N_max
