# Env for the shipped learned policies: incremental setpoints (x_m += a_x 4 mm, theta += a_theta 0.267 rad
# per frame), magnet starting at 1.4 rad tilt, and a 10x heavier normal-force term than MagNav-v0's
# default (w_N = 5): with w_N = 0.5 PPO learned to track but kept the magnet where the pull (and N) is
# largest. The plant, scenario and Table 1 perturbations are MagNav-v0's defaults.
action:
  mode: incremental
termination:
  initial_theta: 1.4
reward:
  normal_weight: 5.0
