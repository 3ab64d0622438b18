# Training env of the shipped learned controllers (`magnav train ... --env-config configs/env/train_general.yaml`).
#
# References: one family drawn per episode from scenarios.TRAIN_FAMILIES (sine: amplitudes 5-30 mm and
# 0.5-2.0 rad/s, which hold the paper's Monte Carlo, Table 4 and bench references; multisine; point-to-point
# moves with dwells), 12 s episodes. The held-out families (chirp, transit, triangle) are never drawn.
# Plant: Table 1's perturbations (sigma 0.1) of mu_F, k_frD and the drive coupling, plus k_r0, as MagNav-v0.
# Sensing: camera noise U(2.5e-5, 1.25e-4) m and a camera latency of 0 or 1 frames, drawn per episode.
# Interface: incremental setpoints (x_m += a_x 4 mm, theta += a_theta 0.267 rad per frame), the relative
# observation frame (offsets from the camera's MO) with x* previewed 3-20 frames ahead and the camera's
# motion over the last 1, 2 and 4 frames; the magnet starts tilted at 1.4 rad.
# Reward: MagNav-v0's terms with a 10x heavier normal-force weight (w_N = 5) and the frames not run charged
# at 50 each when the MO is lost (otherwise losing it would end the penalties early).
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
    - {param: sensor.position_noise, mode: absolute, distribution: uniform, loc: 7.5e-5, sigma: 5.0e-5}
    - {param: sensor.latency_frames, mode: absolute, distribution: uniform, loc: 0.5, sigma: 0.99, minimum: 0, maximum: 1}
