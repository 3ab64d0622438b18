# The paper's bench reference x* = -18 mm sin(0.62 t), two periods (20.3 s), Table 1 perturbations.
# Member of the training family 'sine', but longer than any training episode (12 s).
profile: P
scenario: bench
