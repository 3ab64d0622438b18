# Training env of the shipped learned controllers (magnav train --env-config configs/env/train_general.yaml).
# References: a family drawn per episode from the training families (sine: holds the paper's Monte Carlo,
# Table 4 and bench references; multisine; point-to-point moves with dwells), never the held-out ones.
# Plant: Table 1 perturbations plus k_r0 as in MagNav-v0. Sensing: camera noise scaled by U(0.5, 1.5)
# per episode. Interface: incremental setpoints, the relative observation frame (offsets from the camera's
# MO) with a preview of the reference and three frames of camera history.
profile: P
scenario: train_mix
action:
  mode: incremental
observation:
  frame: relative
  preview_frames: [3, 6, 10, 15, 20]
  history_frames: [1, 2, 4]
termination:
  initial_theta: 1.4
reward:
  normal_weight: 5.0
  lost_weight: 50.0
randomization:
  perturbations:
    - {param: fluid.drag_coefficient, sigma: 0.1}
    - {param: contact.dynamic_friction, sigma: 0.1}
    - {param: drive.coupling, sigma: 0.1}
    - {param: contact.rolling_k0, sigma: 0.1}
    - {param: sensor.position_noise, distribution: uniform, sigma: 0.5}
