# The paper's Sec. 3 / Table 4 simulation setting: x* = -0.03 sin(1.26 t) m, nominal plant (no perturbation).
profile: P
scenario: sim
randomization:
  enabled: false
