# Point-to-point moves with dwells (minimum-jerk steps of 3-25 mm over 0.6-3 s, dwells 0.3-3 s), redrawn
# per trial, Table 1 perturbations. The training family 'point_to_point' on seeds training never used.
profile: P
scenario: point_to_point
