# mode3: the project's improved baseline of the paper's mode 3 (docs/model.md §5.4, §5.8): R_x with the
# friction/drag feed-forward of E6 (a reconstruction, not in the paper), R_Fx, and the inverse problem over
# offset and tilt with the normal load as a constraint. Force gains are Profile P values (times the force scale).
controller: mode3
feedforward: true
k_p: 4.0e-5     # N/m
k_i: 1.0e-4     # N/(m s)
k_d: 2.0e-6     # N s/m
k_f: 0.5        # -
f_max: 6.0e-6   # N
v0: 2.0e-3      # m/s
n_star: 0.8e-6  # N
n_max: 3.0e-6   # N
w_n: 5.0
w_theta: 0.02
w_x: 0.02
