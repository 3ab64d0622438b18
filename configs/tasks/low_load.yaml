# The constrained low-load task (MagNav-LowLoad-v0): the Monte Carlo setting with a normal-force limit of
# 1 uN, a third of the paper's N_max. The safety cost info["cost"] = (1/T_c) int max(0, N - 1 uN) dt / 1 uN
# per step binds: the paper's mode 1 (N up to 2.26 uN) and untrained policies exceed it by far, mode 3
# (NMax about 1.07 uN) slightly. The cost budget per episode is in registration.COST_BUDGETS.
profile: P
scenario: mc
reward:
  normal_limit: 1.0e-6
