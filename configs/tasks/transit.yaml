# Held out: out-and-back transits at constant speed (15-35 mm at 5-25 mm/s, smooth 0.3-1 s speed
# ramps, dwells 0.5-2 s); Table 1 perturbations. No training config draws this family.
profile: P
scenario: transit
