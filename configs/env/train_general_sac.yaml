# Training env of the shipped SAC (configs/agents/sac.yaml): configs/env/train_general.yaml (the same
# references, plant and sensing randomisation and interface as the shipped PPO) with a 2x heavier
# normal-force weight (w_N = 10). Single-seed probes (agents/policies/sac/README.md): with PPO's w_N = 5
# SAC settled at a normal load no lower than mode 3's (NMax ~1.0-1.1 uN after 1.5M steps); with w_N = 20
# it loaded the wall least but tracked worse than mode 3 on the slow references (bench, transit,
# triangle, point-to-point).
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
  normal_weight: 10.0
  lost_weight: 50.0
randomization:
  perturbations:
    - {param: fluid.drag_coefficient, sigma: 0.1}
    - {param: contact.dynamic_friction, sigma: 0.1}
    - {param: drive.coupling, sigma: 0.1}
    - {param: contact.rolling_k0, sigma: 0.1}
    - {param: sensor.position_noise, mode: absolute, distribution: uniform, loc: 7.5e-5, sigma: 5.0e-5}
    - {param: sensor.latency_frames, mode: absolute, distribution: uniform, loc: 0.5, sigma: 0.99, minimum: 0, maximum: 1}
