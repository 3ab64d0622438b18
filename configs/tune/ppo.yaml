# Search space of `magnav tune --algo ppo` (Ray Tune + Optuna + ASHA). `base` holds the hyperparameters not
# searched (an rl_zoo3-format file); `space` one entry per searched hyperparameter:
#   {type: loguniform | uniform, low, high} | {type: int, low, high} | {type: choice, values: [...]}
base: configs/agents/ppo.yaml
space:
  learning_rate: {type: loguniform, low: 1.0e-4, high: 1.0e-3}
  n_epochs: {type: choice, values: [5, 10, 15]}
  batch_size: {type: choice, values: [1024, 2048, 4096]}
  gamma: {type: uniform, low: 0.95, high: 0.995}
  gae_lambda: {type: uniform, low: 0.9, high: 0.99}
