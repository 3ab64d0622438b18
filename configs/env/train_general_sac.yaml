# Training env of the SAC recipe (configs/agents/sac.yaml): configs/env/train_general.yaml (the same
# references, plant and sensing randomisation and interface as the shipped PPO) with a 4x heavier
# normal-force weight (w_N = 20): with the PPO recipe's w_N = 5, SAC settled at a normal load no lower than
# mode 3's (NMax ~1.0-1.1 uN after 1.5M steps; single-seed runs, the README's SAC paragraph).
# SAC is not shipped: see that paragraph.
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
  normal_weight: 20.0
  lost_weight: 50.0
randomization:
  perturbations:
    - {param: fluid.drag_coefficient, sigma: 0.1}
    - {param: contact.dynamic_friction, sigma: 0.1}
    - {param: drive.coupling, sigma: 0.1}
    - {param: contact.rolling_k0, sigma: 0.1}
    - {param: sensor.position_noise, mode: absolute, distribution: uniform, loc: 7.5e-5, sigma: 5.0e-5}
    - {param: sensor.latency_frames, mode: absolute, distribution: uniform, loc: 0.5, sigma: 0.99, minimum: 0, maximum: 1}
