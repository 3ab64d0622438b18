# mode2: the project's improved baseline of the paper's mode 2 (docs/model.md §5.3, §5.8): R_x with the
# friction/drag feed-forward of E6 (a reconstruction, not in the paper), R_Fx, at the fixed tilt theta_2.
# Force gains are Profile P values; the controller multiplies them by the profile's force scale.
controller: mode2
feedforward: true
k_p: 4.0e-5     # N/m
k_i: 1.0e-4     # N/(m s)
k_d: 2.0e-6     # N s/m
k_f: 0.5        # -
f_max: 6.0e-6   # N
v0: 2.0e-3      # m/s
n_target: 1.9e-6  # N: theta_2 = 58 deg at d = 22.5 mm
