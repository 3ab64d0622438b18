# magnav calibrate calibration/paper_controllers.yaml
# The paper presets' gains (configs/controllers/mode*_paper.yaml) fitted closed loop to the paper's Table 5
# and Table 4 at once (paper_controller_targets.yaml); the plant stays the Monte Carlo task's. The same free
# gains fitted to one table alone: paper_controllers_table5.yaml, paper_controllers_table4.yaml. Comparing
# the three says which targets conflict. DE: 8 x 6 candidates per generation, 30
# generations; the closed-loop metrics are rough in the gains (stick-slip), so read the fitted values as a
# region, not a point.
base: tasks/monte_carlo.yaml
targets: paper_controller_targets.yaml
free:
  - {param: controller.mode1-paper.k_p, lower: -1.0, upper: 0.5, start: -0.35}
  - {param: controller.mode1-paper.k_i, lower: 0.1, upper: 3.0, log_scale: true, start: 0.8}
  - {param: controller.mode2-paper.k_p, lower: 1.0e-5, upper: 2.0e-4, log_scale: true, start: 4.4e-5}
  - {param: controller.mode2-paper.k_i, lower: 5.0e-6, upper: 2.0e-4, log_scale: true, start: 4.5e-5}
  - {param: controller.mode3-paper.k_p, lower: 8.0e-6, upper: 1.0e-4, log_scale: true, start: 2.4e-5}
  - {param: controller.mode3-paper.k_i, lower: 5.0e-6, upper: 2.0e-4, log_scale: true, start: 2.0e-5}
popsize: 8
maxiter: 30
seed: 0
