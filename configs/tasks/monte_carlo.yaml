# The paper's Monte Carlo setting (Table 1): x* = 18 mm sin(2 pi 0.25 t), 12 s, Table 1's multiplicative
# Gaussian perturbations (sigma 0.1) of mu_F, k_frD and the drive coupling, plus k_r0 (C21b); camera
# noise 5e-5 m at 30 Hz. A member of the training family 'sine' (split: train).
profile: P
scenario: mc
