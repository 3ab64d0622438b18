# Held out in plant and sensing: the Monte Carlo reference with sigma 0.3 (three times Table 1's) on mu_F,
# k_frD (kept below k_frS), drive coupling and k_r0, twice the camera noise (1e-4 m) and one frame of
# camera latency.
profile: P
scenario: mc
plant:
  sensor:
    position_noise: 1.0e-4
    latency_frames: 1
randomization:
  perturbations:
    - {param: fluid.drag_coefficient, sigma: 0.3}
    - {param: contact.dynamic_friction, sigma: 0.3, maximum: 0.25}
    - {param: drive.coupling, sigma: 0.3}
    - {param: contact.rolling_k0, sigma: 0.3}
