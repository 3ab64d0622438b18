# Search space of `magnav tune --algo sac` (see ppo.yaml for the format).
base: configs/agents/sac.yaml
space:
  learning_rate: {type: loguniform, low: 1.0e-4, high: 1.0e-3}
  batch_size: {type: choice, values: [256, 512, 1024]}
  tau: {type: uniform, low: 0.005, high: 0.02}
  gamma: {type: uniform, low: 0.95, high: 0.995}
