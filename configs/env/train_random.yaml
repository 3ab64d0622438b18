# Training setting that generalises: random multi-sine references, Table 1 perturbations, 1-frame latency.
profile: P
scenario: random
plant:
  sensor:
    latency_frames: 1
