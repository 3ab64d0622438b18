# mode3-paper: the paper's mode 3 as its text describes it (docs/model.md §5.8): R_x on the measured error
# alone (no feed-forward), R_Fx on the model's F'_x, and the joint optimisation of magnet position and tilt
# with the normal load as a constraint. Gains found by hand to Table 5's shape (issue 22); Profile P values.
controller: mode3
feedforward: false
k_p: 2.4e-5     # N/m
k_i: 2.0e-5     # N/(m s)
k_d: 1.2e-6     # N s/m
k_f: 0.5        # -
f_max: 6.0e-6   # N
n_star: 1.1e-6  # N
n_max: 3.0e-6   # N
w_n: 5.0
w_theta: 0.02
w_x: 0.02
