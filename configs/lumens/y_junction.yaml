# A Y-junction: a stem along x to the junction at the origin, the main turning left, the branch "right"
# turning right; the task follows the branch. The branch starts at one of the main's points (the junction).
lumen:
  width: 4.0e-3
  centerline:
    - [-0.030, 0.0]
    - [-0.020, 0.0]
    - [-0.010, 0.0]
    - [0.0, 0.0]
    - [0.010, 0.002]
    - [0.020, 0.006]
    - [0.030, 0.011]
    - [0.040, 0.016]
  branches:
    - name: right
      centerline:
        - [0.0, 0.0]
        - [0.010, -0.002]
        - [0.020, -0.006]
        - [0.030, -0.011]
        - [0.040, -0.016]
  target: right
