# Held out: rounded triangle waves (A 8-25 mm, 0.5-1.6 rad/s): constant speed with fast reversals;
# Table 1 perturbations. No training config draws this family.
profile: P
scenario: triangle
