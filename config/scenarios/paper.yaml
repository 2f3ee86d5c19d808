# The paper's simulation (Zhu et al. 2023, sec. 4), with every value it leaves open
# chosen here and explained. Units: m, kg, s, rad, N, N*m.
name: paper
description: >
  Two planar 2-link arms hold a 2 kg point-mass object and move it along
  x_1(t) = x_2(t) = 0.8 + 0.3 cos t while squeezing it with F_Id = [5, 5, -5, -5] N.
method: fuzzy_smc

arms:
  # Our choice: bases 1.6 m apart on the floor (y = 0), symmetric about x = 0.8 m, the
  # trajectory's centre. Every grasp point of the whole trajectory then lies between
  # 0.58 m and 1.42 m from its base (reach [0, 2] m), far from both singularities
  # (|sin q2| >= 0.55 along the path).
  - base: [0.0, 0.0]             # m, our choice (see above)
    link_lengths: [1.0, 1.0]     # m, paper sec. 4
    link_masses: [1.0, 1.0]      # kg, paper sec. 4
    elbow: up                    # our choice: elbows above the base-to-grasp line, clear of the floor
    grasp_offset: [-0.2, 0.0]    # m, paper R = 0.2 m; our choice: on the left of the centre
  - base: [1.6, 0.0]
    link_lengths: [1.0, 1.0]
    link_masses: [1.0, 1.0]
    elbow: up
    grasp_offset: [0.2, 0.0]     # m, R = 0.2 m on the right

object:
  mass: 2.0                      # kg, paper sec. 4
  gravity: 9.8                   # m/s^2, paper sec. 4

friction:
  space: object                  # our choice: the paper's sec. 4 writes F(x, xdot) on the object axes
  viscous: 0.1                   # N*s/m, paper sec. 4
  coulomb: 0.1                   # N, paper sec. 4
  smoothing: 0.0                 # exact sgn with sgn(0) = 0 (our choice: as printed)

initial:
  # Our choice: at rest, 0.1 m short of x_d(0) = (1.1, 1.1) on each axis, so the
  # transient of the paper's Figs. 3-4 is visible.
  x: [1.0, 1.0]                  # m
  xdot: [0.0, 0.0]               # m/s

reference:
  kind: cosine
  center: [0.8, 0.8]             # m, paper sec. 4
  amplitude: [0.3, 0.3]          # m, paper sec. 4
  omega: 1.0                     # rad/s, paper sec. 4
  phase: [0.0, 0.0]              # rad, paper sec. 4 (both axes the same, as printed)
  F_Id: [5.0, 5.0, -5.0, -5.0]   # N, paper sec. 4

controller:
  lambda_: 10.0                  # 1/s, paper sec. 4 (Lambda = 10 I)
  k_d: 50.0                      # N*s/m, paper sec. 4
  w: 2.0                         # N, paper sec. 4
  K_I: 5.0                       # 1, paper sec. 4
  gamma: 0.01                    # paper sec. 4 (Gamma = 0.01 I)
  # Our choice: the position error x_e. After the transient it sits in the ZO set, so
  # the estimator acts as an adaptive integrator of s and learns slowly varying
  # uncertainty. With the load observer on, the velocity input does as well (ablations,
  # docs/reproduction.md).
  fuzzy_input: error
  theta0: 0.1                    # paper sec. 4
  # Our choice: adapt only in the sliding phase, |s_j| <= 0.2 m/s. Adapting always (as
  # printed) learns the 1 m/s reaching transient as "friction" (weights reach ~7 N)
  # and costs four orders of magnitude in MSE (measured, docs/reproduction.md).
  adapt_gate: 0.2                # m/s
  switching: sign                # paper eq. (17) as printed
  boundary_layer: 0.01           # m/s, used only with switching: saturation
  internal_force: feedforward    # our choice: keeps K_I = 5 stable with a one-period-old wrench
  # Our choice, beyond the paper: the load the model leaves out (mass error, friction),
  # measured from the F/T wrenches and the known arm model, fed forward beside F_hat, with
  # a first-order filter of coefficient 0.5 per tick (docs/reproduction.md, "The load observer").
  load_observer: 0.5             # 1, 0 = off (as printed)
  torque_limit: 0.0              # N*m, 0 = none (the paper gives none)

sim:
  duration: 30.0                 # s, paper Figs. 3-6
  dt: 0.001                      # s, our choice: 1 kHz control
  substeps: 1                    # RK4 steps per period, our choice: 1 ms RK4 is within 1e-7 m of 8 substeps (docs/reproduction.md)
  wrench_delay_steps: 1          # our choice: an F/T sensor reports the previous period
  state_delay_steps: 0
