# The stable region of the internal-force gain K_I against the age of the F/T sample, for
# the paper's law (23) on the measured wrench and for ours (feed-forward of the
# motion-induced internal force): a full grid, 2 x 12 x 5 = 120 runs of 10 s.
# Theory for the paper's law: e(k) = -K_I e(k-d) + ..., stable iff K_I < 1 for every
# delay d (docs/reproduction.md, "The internal-force loop and the stable range of K_I").
name: stability_map
description: >
  K_I against the wrench delay for controller.internal_force paper (eq. 23 on the wrench
  measured d periods earlier) and feedforward (ours), on the paper scenario.
scenario: paper
duration: 10.0
seed: 1
vary:
  controller.internal_force: {grid: [paper, feedforward]}
  controller.K_I: {grid: [0.0, 0.25, 0.5, 0.75, 0.9, 0.95, 1.05, 1.1, 1.5, 2.0, 5.0, 10.0]}
  sim.wrench_delay_steps: {grid: [1, 2, 3, 4, 5]}
maps:
  - [controller.K_I, sim.wrench_delay_steps]
