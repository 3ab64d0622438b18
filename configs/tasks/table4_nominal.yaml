# The paper's Sec. 3 simulation as printed in Table 4: x* = -30 mm sin(1.26 t), 12 s, the nominal plant
# (no randomisation). A calibration setting (configs/calibration/paper_targets.yaml), not a benchmark task.
profile: P
scenario: sim
randomization:
  enabled: false
