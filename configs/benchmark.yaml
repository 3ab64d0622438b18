# The evaluation suite of `magnav benchmark`: named tasks (env configs in configs/tasks/), each declared
# 'train' (a reference family the shipped learned controllers train on, evaluated on trial seeds that
# training never uses) or 'test' (held out: a reference family, or plant and sensing spreads, that no
# training config draws). Every controller runs every task on the same trial seeds, i.e. the same
# sampled plants, references and camera noise.
seed: 7
trials: 500
tasks:
  monte_carlo: {config: tasks/monte_carlo.yaml, split: train}
  table4: {config: tasks/table4.yaml, split: train}
  bench: {config: tasks/bench.yaml, split: train}
  point_to_point: {config: tasks/point_to_point.yaml, split: train}
  chirp: {config: tasks/chirp.yaml, split: test}
  transit: {config: tasks/transit.yaml, split: test}
  triangle: {config: tasks/triangle.yaml, split: test}
  robustness: {config: tasks/robustness.yaml, split: test}
