# magnav calibrate calibration/paper_fit.yaml
# Search for delays that reproduce the paper's tracking errors (docs/model.md §3.5: the paper's Er is
# dominated by a lag its simulator had and its text does not describe): a camera-to-command latency of
# whole frames, the processing delay within a frame and the drives' setpoint bandwidth, fitted to the
# paper's Table 5 and Table 4 (paper_targets.yaml) with the scripted modes 1-3.
base: tasks/monte_carlo.yaml
targets: paper_targets.yaml
free:
  - {param: sensor.latency_frames, lower: 0, upper: 9}
  - {param: sensor.processing_delay, lower: 0.0, upper: 0.033}
  - {param: drive.setpoint_bandwidth, lower: 0.2, upper: 50.0, log_scale: true}
popsize: 6
maxiter: 8
seed: 0
