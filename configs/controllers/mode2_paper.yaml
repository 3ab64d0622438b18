# mode2-paper: the paper's mode 2 as its text describes it (docs/model.md §5.8): R_x on the measured error
# alone (no feed-forward), R_Fx on the model's F'_x, at the fixed tilt theta_2 ("fixed-angle scaling").
# Gains found by hand to Table 5's shape (issue 22); Profile P values (times the force scale).
controller: mode2
feedforward: false
k_p: 4.4e-5     # N/m
k_i: 4.5e-5     # N/(m s)
k_d: 2.2e-6     # N s/m
k_f: 0.5        # -
f_max: 6.0e-6   # N
n_target: 1.9e-6  # N: theta_2 = 58 deg at d = 22.5 mm
