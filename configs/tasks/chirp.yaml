# Held out: a linear chirp A sin(w0 t + beta t^2 / 2), A 10-25 mm, sweeping between 0.3-0.8 and
# 1.5-2.5 rad/s (up or down) over 12 s; Table 1 perturbations. No training config draws this family.
profile: P
scenario: chirp
