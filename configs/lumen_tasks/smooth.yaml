# MagNav-Lumen task: random smooth curves (curvature radius bounded below by 10-25 mm), 60-110 mm long, drawn per episode from the seeded plant stream
# (lumen_geometry.LumenFamilies.smooth). Constant-speed reference 6-12 mm/s along the target route from 4 mm
# after its start to 4 mm before its end; 24 s (720 frames at 30 Hz) covers the longest transit (a 126 mm
# route at 6 mm/s with its 1 s delay and ramp).
profile: P
task:
  family: smooth
  horizon: 24.0
  reference:
    kind: constant_speed
    speed: [0.006, 0.012]
    margin: 0.004
