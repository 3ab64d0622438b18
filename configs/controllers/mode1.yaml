# mode1: the project's improved baseline of the paper's mode 1 (docs/model.md §5.2, §5.8).
# x_m,ref = x* + k_p e + k_i sum e T_v, theta_ref = 0, with e = x* - x_hat (smoothed camera).
controller: mode1
k_p: 1.0      # -
k_i: 0.5      # 1/s
