# mode1-paper: the paper's mode 1 as its text describes it (docs/model.md §5.8): the drive reference from the
# position error alone, "without considering magnetic force magnitude", tilt not controlled.
# Gains found by hand to Table 5's shape (issue 22), not on the trials they are reported on.
controller: mode1
k_p: -0.35    # -
k_i: 0.8      # 1/s
