# Training env of the constrained baseline `ppo-lagrangian`: the task MagNav-LowLoad-v0 (the Monte Carlo
# reference, Table 1 perturbations, a 1 uN normal-force limit) with MagNav-v0's reward (the normal force
# weighted only 0.5: the constraint, not the reward, keeps the load low) and the learned controllers'
# interface (configs/env/train_general.yaml: incremental setpoints, relative observations with preview
# and history), sensing randomised as there, and the frames not run charged when the MO is lost.
profile: P
scenario: mc
action:
  mode: incremental
observation:
  frame: relative
  preview_frames: [3, 6, 10, 15, 20]
  history_frames: [1, 2, 4]
termination:
  initial_theta: 1.4
reward:
  normal_limit: 1.0e-6
  lost_weight: 50.0
randomization:
  perturbations:
    - {param: fluid.drag_coefficient, sigma: 0.1}
    - {param: contact.dynamic_friction, sigma: 0.1}
    - {param: drive.coupling, sigma: 0.1}
    - {param: contact.rolling_k0, sigma: 0.1}
    - {param: sensor.position_noise, mode: absolute, distribution: uniform, loc: 7.5e-5, sigma: 5.0e-5}
    - {param: sensor.latency_frames, mode: absolute, distribution: uniform, loc: 0.5, sigma: 0.99, minimum: 0, maximum: 1}
