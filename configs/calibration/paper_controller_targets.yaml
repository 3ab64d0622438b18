# The paper's printed Table 5 and Table 4 as targets for the paper presets' gains (issue 22 part 2; SI units).
# table5: the Monte Carlo means (n = 500 in the paper; here a few trials per candidate); table4: the nominal
# run of Sec. 3 (one trial, no randomisation), Er / ErMax / NMax as printed (paper Table 4 and Sec. 3 text).
# In is left out: Table 4's In implies runs >= 110 s and Table 5's depends on the horizon (docs/model.md C3).
# Fitted on trial seed 11; the fitted gains are then scored on trial seed 12, which the fit never sees
# (magnav reproduce's Monte Carlo uses seed 7).
tolerance: 0.15
trial_seed: 11
report_trial_seed: 12
settings:
  table5:
    config: tasks/monte_carlo.yaml
    trials: 4
    targets:
      mode1-paper: {Er: 5.814e-3, ErMax: 11.964e-3, NMax: 2.279e-6}
      mode2-paper: {Er: 5.614e-3, ErMax: 10.856e-3, NMax: 1.900e-6}
      mode3-paper: {Er: 5.526e-3, ErMax: 10.570e-3, NMax: 1.233e-6}
  table4:
    config: tasks/table4_nominal.yaml
    trials: 1
    targets:
      mode1-paper: {Er: 4.8e-3, ErMax: 14.6e-3, NMax: 2.0e-6}
      mode2-paper: {Er: 3.3e-3, ErMax: 8.8e-3, NMax: 1.9e-6}
      mode3-paper: {Er: 2.1e-3, ErMax: 8.0e-3, NMax: 0.8e-6}
