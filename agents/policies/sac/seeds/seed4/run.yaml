config:
  profile: P
  plant:
    magnet:
      side_x: 0.02
      side_y: 0.02
      side_z: 0.02
      magnetization: 60000.0
      depth: 0.0225
      y_offset: 0.0
    mo:
      radius: 0.001
      mass: 1.05e-08
      density: 2506.0
      susceptibility: 0.1
      demagnetization: false
      charge: 0.0
    fluid:
      density: 1000.0
      drag_coefficient: 1.0e-08
      wall_factor: 1.0
      min_gap: 5.0e-06
      velocity: 0.0
      drag_law: linear
      shear_thinning: false
      flow_index: 0.75
      reference_speed: 0.001
      speed_regularization: 0.0001
      permittivity: 80.0
    contact:
      model: constraint
      stiffness: 28.0
      damping: 0.0011
      static_friction: 0.25
      dynamic_friction: 0.15
      stribeck_depth: 0.2
      stribeck_speed: 0.005
      rolling_k0: 0.00011
      rolling_gamma: 51.0
      wall_z: 0.0
    drive:
      model: dc
      torque_constant_x: 0.21
      torque_constant_theta: 0.16
      backemf_x: 0.2
      backemf_theta: 0.15
      efficiency_x: 0.9
      efficiency_theta: 0.9
      inductance_x: 0.0068
      inductance_theta: 0.0045
      resistance_x: 1.2
      resistance_theta: 0.8
      carriage_mass: 0.5
      transmission: 0.001
      rotor_inertia_x: 3.0e-05
      viscous_x: 1.0e-05
      gear_ratio_theta: 20.0
      rotor_inertia_theta: 1.0e-05
      holder_inertia: 2.0e-05
      viscous_theta: 1.0e-05
      voltage_limit: 24.0
      kp_x: 10000.0
      kd_x: 0.0
      kp_theta: 60.0
      kd_theta: 0.0
      x_min: -0.06
      x_max: 0.06
      setpoint_bandwidth: .inf
      couple_c: 0.3
      couple_period: 0.01
    sensor:
      camera_rate: 30.0
      position_noise: 5.0e-05
      rotation_noise: 0.02
      latency_frames: 0
      processing_delay: 0.0
      encoder_resolution_x: 0.0
      encoder_resolution_theta: 0.0
    numerics:
      max_substep: 0.0002
      force_model: table
      table_dx_step: 0.0001
      table_dx_half_range: 0.06
      table_theta_step: 0.008726646259971648
    gravity: 9.81
  scenario:
    kind: family
    amplitude: 0.018
    omega: 1.5707963267948966
    phase: 0.0
    offset: 0.0
    components: []
    shapes: []
    random_amplitude:
    - 0.004
    - 0.025
    random_omega:
    - 0.3
    - 2.0
    random_components: 2
    families:
    - sine
    - multisine
    - point_to_point
    family:
      sine:
        amplitude:
        - 0.005
        - 0.03
        omega:
        - 0.5
        - 2.0
      multisine:
        components:
        - 2
        - 4
        amplitude:
        - 0.005
        - 0.025
        omega:
        - 0.3
        - 2.0
      point_to_point:
        step:
        - 0.003
        - 0.025
        duration:
        - 0.6
        - 3.0
        dwell:
        - 0.3
        - 3.0
        first_dwell:
        - 0.0
        - 2.0
      chirp:
        amplitude:
        - 0.01
        - 0.025
        omega_low:
        - 0.3
        - 0.8
        omega_high:
        - 1.5
        - 2.5
      transit:
        distance:
        - 0.015
        - 0.035
        speed:
        - 0.005
        - 0.025
        ramp:
        - 0.3
        - 1.0
        dwell:
        - 0.5
        - 2.0
      triangle:
        amplitude:
        - 0.008
        - 0.025
        omega:
        - 0.5
        - 1.6
        rounding:
        - 0.02
        - 0.1
    bound: 0.035
    horizon: 12.0
  randomization:
    enabled: true
    perturbations:
    - param: fluid.drag_coefficient
      mode: scale
      distribution: normal
      sigma: 0.1
      loc: 0.0
      minimum: 1.0e-12
      maximum: .inf
    - param: contact.dynamic_friction
      mode: scale
      distribution: normal
      sigma: 0.1
      loc: 0.0
      minimum: 1.0e-12
      maximum: .inf
    - param: drive.coupling
      mode: scale
      distribution: normal
      sigma: 0.1
      loc: 0.0
      minimum: 1.0e-12
      maximum: .inf
    - param: contact.rolling_k0
      mode: scale
      distribution: normal
      sigma: 0.1
      loc: 0.0
      minimum: 1.0e-12
      maximum: .inf
    - param: sensor.position_noise
      mode: absolute
      distribution: uniform
      sigma: 5.0e-05
      loc: 7.5e-05
      minimum: 1.0e-12
      maximum: .inf
    - param: sensor.latency_frames
      mode: absolute
      distribution: uniform
      sigma: 0.99
      loc: 0.5
      minimum: 0.0
      maximum: 1.0
  action:
    mode: incremental
    x_range: 0.06
    theta_range: 1.5707963267948966
    x_step: 0.004
    theta_step: 0.26666666666666666
    residual: none
    residual_scale: 0.5
  observation:
    frame: relative
    preview_frames:
    - 3
    - 6
    - 10
    - 15
    - 20
    history_frames:
    - 1
    - 2
    - 4
  reward:
    tracking_weight: 2.0
    error_scale: 0.001
    tracking_power: 1.0
    normal_weight: 20.0
    normal_scale: 1.0e-06
    action_rate_weight: 0.1
    normal_limit: 3.0e-06
    lost_weight: 50.0
    cost_weight: 0.0
  termination:
    lost_distance: 0.02
    initial_theta: 1.4
versions:
  python: 3.11.7
  platform: Linux-6.18.44-fc-v2836-x86_64-with-glibc2.36
  magnav-gym: 0.2.0
  numpy: 2.4.6
  scipy: 1.17.1
  numba: 0.68.1
  gymnasium: 1.4.0
  stable-baselines3: 2.9.2
  torch: 2.13.0+cpu
seeds:
  seed: 4
argv:
- .venv/bin/magnav
- train
- --algo
- sac
- --seed
- '4'
- --out
- runs/train/sac-wn20/seed4
train:
  algo: sac
  seed: 4
  total_timesteps: 2000000
  n_envs: 32
  wall_seconds_this_run: 1652.5501189509996
  env_steps_per_s: 1210.250737369196
  hyperparameters:
    policy: MlpPolicy
    normalize: true
    n_envs: 32
    seed: 4
    learning_rate: 0.0003
    buffer_size: 1000000
    batch_size: 256
    learning_starts: 2000
    gamma: 0.98
    tau: 0.01
    train_freq: 1
    gradient_steps: 1
    ent_coef: auto_0.05
    policy_kwargs:
      net_arch:
      - 128
      - 128
  resumed: false
  torch_threads: 1
  runs:
  - from_checkpoint: null
    env_steps: 2000000
    wall_seconds: 1652.5501189509996
