# A quarter-turn arc of radius 30 mm, 4 mm wide (metres throughout). The spline passes through the points;
# points every 7.5 degrees keep its curvature within 0.1 % of 1/R away from the ends.
lumen:
  width: 4.0e-3
  centerline:
    - [-0.0400, -0.0200]
    - [-0.0361, -0.0198]
    - [-0.0322, -0.0190]
    - [-0.0285, -0.0177]
    - [-0.0250, -0.0160]
    - [-0.0218, -0.0138]
    - [-0.0188, -0.0112]
    - [-0.0162, -0.0082]
    - [-0.0140, -0.0050]
    - [-0.0123, -0.0015]
    - [-0.0110, 0.0022]
    - [-0.0102, 0.0061]
    - [-0.0100, 0.0100]
  target: main
