# The paper's printed simulation results as calibration targets (SI units; null = not printed or lost).
# table5: the Monte Carlo means (n = 500, Table 1 perturbations); table4: the nominal run of Sec. 3 (one
# trial, no randomisation), whose In values are an order of magnitude above Table 5's for the same
# reference and are left out (docs/model.md C3, C4).
tolerance: 0.15
trial_seed: 7
settings:
  table5:
    config: tasks/monte_carlo.yaml
    trials: 8
    targets:
      mode1: {Er: 5.81e-3, ErMax: 11.96e-3, In: 6.237e-11, NMax: 2.279e-6}
      mode2: {Er: 5.61e-3, ErMax: 10.86e-3, In: 4.332e-11, NMax: 1.900e-6}
      mode3: {Er: 5.53e-3, ErMax: 10.57e-3, In: 1.043e-11, NMax: 1.233e-6}
  table4:
    config: tasks/table4_nominal.yaml
    trials: 1
    targets:
      mode1: {Er: 4.8e-3, NMax: 2.0e-6}
      mode2: {NMax: 1.9e-6}
      mode3: {NMax: 0.8e-6}
