# The parameters the example log was generated with (the fit should recover them)
contact.dynamic_friction: 0.19
contact.rolling_k0: 0.00013
fluid.drag_coefficient: 1.15e-08
drive.coupling: 0.85
sensor.latency_frames: 2
