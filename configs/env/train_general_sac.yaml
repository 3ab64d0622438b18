# Training env of the shipped SAC (configs/agents/sac.yaml): configs/env/train_general.yaml (the same
# references, plant and sensing randomisation and interface as the shipped PPO) with a different reward:
# the tracking term is the frame's RMS error, linear (tracking_power 1, weight 2), not its mean square,
# and the normal-force weight is 4x PPO's (w_N = 20). Why (agents/policies/sac/README.md): with the
# quadratic term, small errors have almost no slope next to the normal-force term, and SAC's Er stopped
# at ~0.45-0.8 mm on the slow references whatever else was changed; at a 0.3 mm error the linear term
# has 3.3x the quadratic one's slope. With w_N = 10, SAC pushed the MO towards +x with the magnet's tilt,
# the magnet level with it, at a higher wall load, and that push fell short under the held-out
# robustness task's larger rolling resistance; with w_N = 20 the magnet leads the MO by its offset in
# both directions, as the shipped PPO's does, and the wall load is lower.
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
  tracking_weight: 2.0
  tracking_power: 1.0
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
