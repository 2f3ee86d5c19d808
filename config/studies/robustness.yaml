# How far the proposed controller holds on a plant it does not know: payload, friction,
# sensor noise and sensor delay drawn at random, 1000 runs of 10 s on the paper's set-up.
# python -m dualarm_sim.study robustness --out out/robustness (docs/studies.md)
name: robustness
description: >
  The paper scenario's controller (published gains, our documented choices) on 1000 random
  plants: the true object mass 1-4 kg against a model that keeps 2 kg, friction up to 5x the
  printed level, sensor noise on positions, velocities and wrenches, and the F/T and state
  samples up to a few periods old.
scenario: paper
duration: 10.0                   # s per run
samples: 1000
seed: 1
set:
  controller.model_object_mass: 2.0    # kg: the controller's model keeps the paper's 2 kg
vary:
  object.mass: {uniform: [1.0, 4.0]}               # kg, the true plant
  friction.viscous: {uniform: [0.0, 0.5]}          # N*s/m (paper 0.1)
  friction.coulomb: {uniform: [0.0, 0.5]}          # N (paper 0.1)
  sim.noise_position: {loguniform: [1.0e-6, 1.0e-3]}   # m and rad, std. dev.
  sim.noise_velocity: {loguniform: [1.0e-5, 5.0e-2]}   # m/s and rad/s, std. dev.
  sim.noise_wrench: {uniform: [0.0, 1.0]}          # N, std. dev.
  sim.wrench_delay_steps: {choice: [1, 2, 3, 5]}   # periods (1: the previous tick, as the scenario)
  sim.state_delay_steps: {choice: [0, 1, 2, 5, 10]}  # periods
maps:                            # what the figures pair (summary.md ranks every parameter)
  - [sim.noise_velocity, sim.noise_position]
  - [sim.noise_velocity, sim.state_delay_steps]
  - [sim.noise_wrench, sim.wrench_delay_steps]
  - [object.mass, sim.state_delay_steps]
