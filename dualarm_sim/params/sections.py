"""The one parameter schema: a frozen dataclass per section of a scenario, whose fields carry
units, bounds and sources.

Every model, controller, reference and simulation value is declared here once, with
`param(...)`. The same declarations feed

- validation (`__post_init__` of every dataclass): a bad value raises
  :class:`ParameterError` naming the parameter, its value and the allowed range;
- the scenario YAML files in ``config/`` (:mod:`dualarm_sim.params.scenario`);
- the ROS 2 parameter declarations and their descriptors (``dualarm_ros``);
- the generated parameter documentation (:func:`schema_rows`).

Paper values cite their equation or section of Zhu et al. (2023); values it leaves open say "our choice" and why.

>>> ControllerParams(k_d=-1.0)
Traceback (most recent call last):
...
dualarm_sim.errors.ParameterError: controller.k_d = -1.0 is out of range: allowed [0, 2000] N*s/m
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Iterator

from dualarm_sim.errors import ParameterError
from dualarm_sim.params.plant import PlantParams
from dualarm_sim.params.schema import Spec, Validated, param

PAPER = "Zhu et al. 2023"


@dataclass(frozen=True)
class ArmParams(Validated):
    """One planar two-link arm with point masses at the distal end of each link (paper sec. 4)."""

    SECTION = "arm"
    base: tuple = param((0.0, 0.0), "m", "base position p_WB in the world frame", length=2)
    link_lengths: tuple = param((1.0, 1.0), "m", "link lengths l_i1, l_i2", lo=0.0, lo_open=True,
                                length=2, source=f"{PAPER} sec. 4")
    link_masses: tuple = param((1.0, 1.0), "kg", "point masses m_i1, m_i2 at the link ends", lo=0.0,
                               lo_open=True, length=2, source=f"{PAPER} sec. 4")
    elbow: str = param("up", "", "elbow branch of the inverse kinematics (up: elbow above the "
                       "base-to-grasp line)", choices=("up", "down"))
    grasp_offset: tuple = param((0.0, 0.0), "m", "grasp point relative to the object's centre, r_OG "
                                "(the paper gives R = 0.2 m but not where)", length=2)


@dataclass(frozen=True)
class ObjectParams(Validated):
    """The held object: a point mass (paper eq. 5, sec. 4)."""

    SECTION = "object"
    mass: float = param(2.0, "kg", "object mass m_o", lo=0.0, lo_open=True, source=f"{PAPER} sec. 4")
    gravity: float = param(9.8, "m/s^2", "gravitational acceleration g (acts along -y)", lo=0.0,
                           source=f"{PAPER} sec. 4")


@dataclass(frozen=True)
class FrictionParams(Validated):
    """Viscous plus Coulomb friction, F = b v + c sgn(v) per coordinate (paper sec. 4)."""

    SECTION = "friction"
    space: str = param("object", "", "where friction acts: on the object coordinates x (as the "
                       "paper's simulation section writes it) or on every joint (eq. 1)",
                       choices=("object", "joint"))
    viscous: float = param(0.1, "N*s/m or N*m*s/rad", "viscous coefficient b", lo=0.0,
                           source=f"{PAPER} sec. 4")
    coulomb: float = param(0.1, "N or N*m", "Coulomb level c", lo=0.0, source=f"{PAPER} sec. 4")
    smoothing: float = param(0.0, "m/s or rad/s", "0: exact sgn(v) with sgn(0) = 0; > 0: "
                             "tanh(v / smoothing)", lo=0.0)


@dataclass(frozen=True)
class ControllerParams(Validated):
    """Gains and options of the fuzzy adaptive robust sliding-mode controller (eqs. 15-25)."""

    SECTION = "controller"
    lambda_: float = param(10.0, "1/s", "sliding-surface slope Lambda (eq. 15-16)", lo=0.0,
                           lo_open=True, hi=500.0, source=f"{PAPER} sec. 4 (upper bound: Lambda * dt <= 0.5)")
    k_d: float = param(50.0, "N*s/m", "sliding-variable damping k_d (eq. 17)", lo=0.0, hi=2000.0,
                       source=f"{PAPER} sec. 4 (upper bound: k_d * dt / m_o <= 1, the discrete "
                              "velocity loop's stability)")
    w: float = param(2.0, "N", "robust switching gain w (eq. 17)", lo=0.0, hi=1000.0,
                     source=f"{PAPER} sec. 4 (upper bound: our choice, far beyond any force here)")
    K_I: float = param(5.0, "1", "internal-force feedback gain K_I (eq. 23)", lo=0.0, hi=100.0,
                       source=f"{PAPER} sec. 4 (upper bound: our choice; in 'paper' mode only "
                              "K_I < 1 is stable, see docs/reproduction.md)")
    gamma: float = param(0.01, "1", "adaptation gain Gamma; the law uses Gamma^-1 (eq. 18)", lo=1e-5,
                         hi=1e6, source=f"{PAPER} sec. 4 (bounds: our choice; Gamma^-1 > 1e5 "
                                        "adapts faster than the 1 kHz loop can follow)")
    fuzzy_input: str = param("velocity", "", "input of each fuzzy system: object velocity "
                             "(textbook origin), position (as printed) or position error",
                             choices=("velocity", "position", "error"))
    fuzzy_centers: tuple = param((-math.pi / 6, -math.pi / 12, 0.0, math.pi / 12, math.pi / 6),
                                 "input units", "membership centres NB NS ZO PS PB (sec. 4)",
                                 source=f"{PAPER} sec. 4")
    fuzzy_width: float = param(math.pi / 24, "input units", "Gaussian membership width (sec. 4)",
                               lo=1e-6, source=f"{PAPER} sec. 4 (lower bound: our choice; at 1e-309 "
                                               "squaring the scaled distance overflowed)")
    theta0: float = param(0.1, "N", "initial value of every fuzzy weight (sec. 4)",
                          source=f"{PAPER} sec. 4")
    adapt: bool = param(True, "", "run the adaptive law (18); false freezes the weights")
    adapt_gate: float = param(0.0, "m/s", "adapt axis j only while |s_j| <= adapt_gate (the sliding "
                              "phase), so the reaching transient is not learned as uncertainty; "
                              "0 adapts always, as printed", lo=0.0)
    fuzzy: bool = param(True, "", "add the fuzzy estimate F_hat (eq. 17, 20) to the control")
    switching: str = param("saturation", "", "robust term: sign as printed, or boundary layer "
                           "sat(s / boundary_layer)", choices=("sign", "saturation"))
    boundary_layer: float = param(0.01, "m/s", "boundary-layer width phi of sat(s/phi)", lo=0.0,
                                  lo_open=True)
    torque_limit: float = param(0.0, "N*m", "symmetric joint torque limit; 0 disables it", lo=0.0, hi=1.0e4,
                                source="our choice (upper bound: the plant's graph.max_command_torque default)")
    internal_force: str = param("feedforward", "", "internal-force law: 'paper' (eq. 23 on the "
                                "wrench measured one period earlier), 'instantaneous' (eq. 23 on "
                                "the current internal force, algebraic loop solved), "
                                "'feedforward' (instantaneous plus model feed-forward of the "
                                "motion-induced internal force)",
                                choices=("paper", "instantaneous", "feedforward"))
    disturbance_filter: float = param(1.0, "1", "first-order filter coefficient alpha for the "
                                      "internal-force model-error estimate (1: no filtering)",
                                      lo=0.0, lo_open=True, hi=1.0)
    load_observer: float = param(0.0, "1", "filter coefficient beta of the wrench-based load "
                                 "observer: the object's unmodelled load (mass error, friction), "
                                 "measured from the F/T wrenches and the arm model, is fed forward "
                                 "in the position law; 0 disables it (as printed), 1 is unfiltered",
                                 lo=0.0, hi=1.0, source="our choice, beyond the paper (docs/reproduction.md)")
    model_object_mass: float = param(0.0, "kg", "object mass the controller's model uses; 0 means "
                                     "the plant's true mass", lo=0.0)


@dataclass(frozen=True)
class BaselineParams(Validated):
    """The comparison method: adaptive position control without friction compensation ([29])."""

    SECTION = "baseline"
    lambda_: float = param(10.0, "1/s", "sliding-surface slope", lo=0.0, lo_open=True, hi=500.0)
    k_d: float = param(50.0, "N*s/m", "damping on the sliding variable", lo=0.0, hi=2000.0)
    gamma_mass: float = param(5.0, "kg*s^2/m^2 per s", "adaptation rate of the object-mass "
                              "estimate", lo=0.0, hi=1.0e4)
    mass0: float = param(0.0, "kg", "initial object-mass estimate; 0 means the controller model's mass",
                         lo=0.0)


@dataclass(frozen=True)
class ReferenceParams(Validated):
    """Desired object trajectory x_d(t) and desired internal force F_Id(t)."""

    SECTION = "reference"
    kind: str = param("cosine", "", "trajectory kind", choices=("cosine", "circle", "waypoints"))
    center: tuple = param((0.8, 0.8), "m", "cosine offset / circle centre", length=2,
                          source=f"{PAPER} sec. 4")
    amplitude: tuple = param((0.3, 0.3), "m", "cosine amplitude per axis", length=2,
                             source=f"{PAPER} sec. 4")
    omega: float = param(1.0, "rad/s", "angular frequency of the cosine or circle", lo=0.0,
                         source=f"{PAPER} sec. 4")
    phase: tuple = param((0.0, 0.0), "rad", "cosine phase per axis", length=2,
                         source=f"{PAPER} sec. 4")
    radius: float = param(0.2, "m", "circle radius", lo=0.0)
    waypoints: tuple = param((0.8, 0.8, 1.0, 0.9, 0.7, 1.0), "m", "flat list x0, y0, x1, y1, ... "
                             "of waypoints joined by quintic segments at rest")
    segment_time: float = param(2.0, "s", "duration of each quintic segment", lo=0.0, lo_open=True)
    F_Id: tuple = param((5.0, 5.0, -5.0, -5.0), "N", "desired internal force F_Id, stacked per arm "
                        "(must satisfy J_o^T F_Id = 0)", source=f"{PAPER} sec. 4")
    F_Id_step_time: float = param(0.0, "s", "time of a step in the squeeze force; 0 disables it", lo=0.0)
    F_Id_step: tuple = param((), "N", "F_Id after the step (same layout as F_Id)")


@dataclass(frozen=True)
class InitialState(Validated):
    """Initial object state; the joint state follows from inverse kinematics."""

    SECTION = "initial"
    x: tuple = param((1.0, 1.0), "m", "initial object position x(0)", length=2)
    xdot: tuple = param((0.0, 0.0), "m/s", "initial object velocity", length=2)


@dataclass(frozen=True)
class SimParams(Validated):
    """Sampling, integration, sensing and divergence detection."""

    SECTION = "sim"
    duration: float = param(30.0, "s", "simulated time", lo=0.0, lo_open=True, hi=3600.0,
                            source=f"{PAPER} Figs. 3-6 (upper bound ours: an hour, MAX_TICKS at 1 ms)")
    dt: float = param(0.001, "s", "control period; torque is held constant over it", lo=1e-6,
                      hi=0.1)
    substeps: int = param(2, "1", "RK4 plant steps per control period", lo=1, hi=1000)
    wrench_delay_steps: int = param(1, "periods", "age of the wrench sample the controller sees: "
                                    "1 = sampled at the previous tick, right after that tick's "
                                    "command took effect (an F/T sensor cannot see the command "
                                    "not yet applied)", lo=1, hi=100)
    state_delay_steps: int = param(0, "periods", "age of the joint/object state the controller sees",
                                   lo=0, hi=100)
    noise_position: float = param(0.0, "m, rad", "std. dev. of position and joint-angle noise", lo=0.0)
    noise_velocity: float = param(0.0, "m/s, rad/s", "std. dev. of velocity noise", lo=0.0)
    noise_wrench: float = param(0.0, "N", "std. dev. of wrench noise", lo=0.0)
    seed: int = param(0, "1", "seed of the sensor-noise generator", lo=0)
    divergence_force: float = param(1.0e3, "N", "|F_I - F_Id| above this stops the run as diverged",
                                    lo=0.0, lo_open=True)
    divergence_error: float = param(1.0, "m", "|x - x_d| above this stops the run as diverged",
                                    lo=0.0, lo_open=True)
    min_sin_elbow: float = param(1.0e-3, "1", "|sin q_i2| below this is a singular configuration",
                                 lo=0.0, lo_open=True, hi=1.0)


@dataclass(frozen=True)
class GraphParams(Validated):
    """How the ROS graph runs the scenario (ignored by the offline simulator)."""

    SECTION = "graph"
    watchdog_timeout: float = param(0.01, "s (plant time)", "without a valid command for this long the "
                                    "plant switches to the safe hold", lo=0.0, lo_open=True)
    hold_damping: float = param(50.0, "N*m*s/rad", "joint damping of the safe hold (gravity "
                                "compensation plus damping)", lo=0.0,
                                source="our choice: stops the object within ~26 mm from 0.42 m/s")
    hold_ramp: float = param(0.05, "s", "the safe hold's damping ramps from 10 % to full over this long, "
                             "so a brief gap in commands barely disturbs the motion (a drive's soft stop)",
                             lo=0.0)
    max_command_torque: float = param(1.0e4, "N*m", "the plant rejects commands beyond this magnitude",
                                      lo=0.0, lo_open=True)
    lockstep_timeout: float = param(1.0, "s (wall)", "sim clock: without a command for this long the "
                                    "plant stops waiting and steps on its own (watchdog applies)",
                                    lo=0.0, lo_open=True)
    start_delay: float = param(1.0, "s (wall)", "wall clock, standalone: the plant starts this long "
                               "after it comes up, when no epoch is given", lo=0.0)
    reference_horizon: float = param(0.2, "s", "how far ahead of now the streamed reference reaches", lo=0.01)
    reference_period: float = param(0.02, "s", "how often the reference node sends a window of new knots "
                                    "(a window holds the knots of one period: small, so decoding it "
                                    "never delays a 1 kHz tick)", lo=0.001)
    catch_up_wait: float = param(0.0006, "s (wall)", "wall clock: when the plant is behind the wall "
                                 "clock (after the machine stalled), it waits up to this long for the "
                                 "command answering each state before it steps on, so control stays in "
                                 "the loop while it catches up (0: catch up with the held command); a tick "
                                 "less than a period late waits at most until half a period past its deadline",
                                 lo=0.0, hi=0.001,
                                 source="our choice: above the median state-to-command latency (0.36 ms), "
                                        "below one period, so catching up always gains time")
    controller_phase: float = param(0.0001, "s", "wall clock: controller tick k opens this long after "
                                    "plant period k starts and computes as soon as state k and its "
                                    "wrench sample are in", lo=0.0)
    state_timeout: float = param(0.05, "s", "the controller stops commanding and reports ERROR when "
                                 "no new state has arrived for this long", lo=0.0, lo_open=True)
    controller_state_every: int = param(1, "ticks", "publish /controller/state every N ticks", lo=1,
                                        hi=1000)
    compiled_kernels: bool = param(False, "", "the nodes run the plant kernels compiled with numba "
                                   "(dualarm_sim.jit) instead of as Python (the same results to the bit; "
                                   "Python where numba is not installed); run_all's composed graph on the "
                                   "wall clock turns it on",
                                   source="our choice: a node started alone loads numba and the kernels at "
                                          "start-up (seconds on a loaded machine, out of its start-up "
                                          "allowance); in the composed graph the plant's RK4 and the "
                                          "controller's model terms as Python were about a fifth of a core, "
                                          "and run_all compiles them once per checkout before it starts "
                                          "(docs/performance.md, the CPU budget)")
    throttle_rate: float = param(30.0, "Hz (plant time)", "wall clock: the plant also sends its states and "
                                 "wrench samples this often on /joint_states_throttle, /arm<i>/wrench_throttle "
                                 "(topic_tools' naming) for observers that need no more, e.g. the viz; 0: off",
                                 lo=0.0, hi=1000.0, source="our choice: the viz node's scene rate "
                                 "(docs/performance.md, the viz node)")
    publish_multiarray: bool = param(False, "", "also publish std_msgs/Float64MultiArray efforts on "
                                     "/effort_controller/commands (ros2_control convention), the same numbers "
                                     "as /joint_commands", source="our choice: off, since every 1 kHz stream "
                                     "costs its writer and each reader (docs/performance.md, the CPU budget)")


@dataclass(frozen=True)
class RunParams(Validated):
    """How a launcher starts the nodes of one run: the same values on every node, set at
    start-up and read-only (not part of a scenario; ``run_all`` passes them)."""

    lockstep: bool = param(False, "", "sim clock: the plant publishes /clock and steps when the command "
                           "answering its state has arrived; the controller computes as soon as a tick's "
                           "state, wrench and reference are in, the reference follows /clock")
    epoch_ns: int = param(0, "ns (wall, since the Unix epoch)", "wall clock: plant time 0, the same on every "
                          "node; 0: the plant and the reference start graph.start_delay after they come up, "
                          "the controller takes the first state it receives as tick 0; lockstep starts at 0",
                          lo=0)
    observers: int = param(0, "subscribers", "lockstep: the plant's first step and the controller's first "
                           "answer wait until object/state, controller/state and the 1 kHz streams have this "
                           "many subscribers besides the loop's own (run_all counts its monitor and "
                           "recorder), as each node's own writers see them, so no one misses the start",
                           lo=0, hi=64)
    recorder: str = param("", "node name", "lockstep: a recorder that must have every message from "
                          "the first (run_all's --record: /recorder); the plant's first step and the "
                          "controller's first answer also wait until each of their writers has it as a "
                          "subscriber ('' = none)", allowed="a fully qualified node name (/name), or empty")

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.recorder and (not self.recorder.startswith("/") or any(c.isspace() for c in self.recorder)):
            raise ParameterError(f"recorder = {self.recorder!r} is not allowed: "
                                 "a fully qualified node name (/name), or empty")



SECTIONS: dict[str, type] = {"object": ObjectParams, "friction": FrictionParams, "initial": InitialState,
                             "reference": ReferenceParams, "controller": ControllerParams,
                             "baseline": BaselineParams, "sim": SimParams, "graph": GraphParams,
                             "plant": PlantParams}



def parameter_names(k: int) -> list[str]:
    """Every override name of a scenario with ``k`` arms: ``method``, ``<section>.<name>``
    and ``arm<i>.<name>`` (``i`` = 1..k), as the ROS nodes declare them."""
    names = ["method"] + [f"{s}.{f.name}" for s, cls in SECTIONS.items() for f in dataclasses.fields(cls)]
    return names + [f"arm{i}.{f.name}" for i in range(1, k + 1) for f in dataclasses.fields(ArmParams)]



def schema_rows() -> Iterator[tuple[str, Any, Spec]]:
    """Yield ``(dotted_name, default, spec)`` for every parameter, arms first."""
    for cls, prefix in [(ArmParams, "arms[i]")] + [(c, s) for s, c in SECTIONS.items()]:
        for f in dataclasses.fields(cls):
            spec = f.metadata.get("spec")
            if spec is None:
                continue
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            yield f"{prefix}.{f.name}", default, spec
