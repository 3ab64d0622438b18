"""The YAML configs shipped with magnav-gym, installed as the package ``magnav_gym.configs`` (data only):
``env/`` (env configs), ``tasks/`` and ``benchmark.yaml`` (the evaluation suite), ``agents/`` (rl_zoo3
hyperparameters). ``magnav_gym.config.make_config("configs/env/mc.yaml")`` finds them from any folder."""
