# The robustness study on both engines: the same random plants (common draws) on our
# closed-chain model and on MuJoCo (plant.* defaults: RK4 at 0.2 ms, near-rigid grasps),
# 2 x 50 runs of 10 s (about 100 s on one worker; a MuJoCo run about 1.6 s).
# python -m dualarm_sim.study robustness_engines -o out/robustness_engines (docs/mujoco.md)
name: robustness_engines
description: >
  The paper scenario's controller (published gains, our documented choices) on 50 random
  plants, each on the analytic engine and on MuJoCo: the true object mass 1-4 kg against a
  model that keeps 2 kg, friction up to 5x the printed level, sensor noise, and the F/T and
  state samples up to a few periods old.
scenario: paper
duration: 10.0                   # s per run
samples: 50
seed: 1
set:
  controller.model_object_mass: 2.0    # kg: the controller's model keeps the paper's 2 kg
vary:
  plant.engine: {grid: [analytic, mujoco]}
  object.mass: {uniform: [1.0, 4.0]}               # kg, the true plant
  friction.viscous: {uniform: [0.0, 0.5]}          # N*s/m (paper 0.1)
  friction.coulomb: {uniform: [0.0, 0.5]}          # N (paper 0.1)
  sim.noise_position: {loguniform: [1.0e-6, 1.0e-3]}   # m and rad, std. dev.
  sim.noise_velocity: {loguniform: [1.0e-5, 5.0e-2]}   # m/s and rad/s, std. dev.
  sim.noise_wrench: {uniform: [0.0, 1.0]}          # N, std. dev.
  sim.wrench_delay_steps: {choice: [1, 2, 3, 5]}   # periods (1: the previous tick, as the scenario)
  sim.state_delay_steps: {choice: [0, 1, 2, 5, 10]}  # periods
maps:
  - [plant.engine, object.mass]
  - [plant.engine, sim.noise_velocity]
  - [plant.engine, sim.state_delay_steps]
