# The position-loop gains around the published ones (Lambda = 10, k_d = 50, w = 2):
# a full grid, 5 x 5 x 3 = 75 runs of 10 s on the paper scenario.
name: gain_sweep
description: >
  The sliding-surface slope Lambda, the damping k_d and the switching gain w of eq. (17)
  around the published values, on the paper scenario.
scenario: paper
duration: 10.0
seed: 1
vary:
  controller.lambda_: {grid: [2.5, 5.0, 10.0, 20.0, 40.0]}   # 1/s
  controller.k_d: {grid: [10.0, 25.0, 50.0, 100.0, 200.0]}   # N*s/m
  controller.w: {grid: [0.0, 2.0, 8.0]}                      # N
maps:
  - [controller.lambda_, controller.k_d]
