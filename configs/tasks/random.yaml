# A reference drawn per episode from the training families (sine, multisine, point-to-point moves with
# dwells; scenarios.TRAIN_FAMILIES), Table 1 perturbations: the general tracking task to train on
# (MagNav-Random-v0). The held-out families (chirp, transit, triangle) are never drawn.
profile: P
scenario: train_mix
