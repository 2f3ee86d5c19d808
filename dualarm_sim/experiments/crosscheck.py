"""``python -m dualarm_sim.experiments.crosscheck``: the two engines open loop, on the same torque sequences.

Three sequences of joint torques, one per control period (``sim.dt``), held over the period:

- ``fall``: no torque, the cell falls from the initial state;
- ``hold_sine``: the torques that hold the object at rest with the desired squeeze F_Id
  (tau_i = G_i + J_i^T F_e_i, eq. 1, with F_e_i carrying m_o g / k each), plus a sinusoid of
  1 N*m at 1 Hz on every joint, each joint its own phase;
- ``controller``: the torques the scenario's own controller (the paper's, at the published
  gains) applied in the analytic closed loop, replayed open loop.

Each runs on the analytic engine (the reference: ``sim.substeps`` RK4 steps a period) and
on MuJoCo for every combination of ``plant.timestep``, ``plant.solref_timeconst``, grasp
impedance ``plant.solimp`` and integrator asked for; the table gives, over the run, the
largest difference of the object's position, of the joint angles, and of each grasp's
force. A run the analytic model cannot continue (a singular or unreachable arm, where the
closed chain of eq. 14 does not exist) is compared up to that time, which the table gives.
The analytic engine's own integration error (``sim.substeps`` against 20 times as many) is
the first row.
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np

from dualarm_sim import cli
from dualarm_sim.errors import DualarmError
from dualarm_sim.params.scenario import Scenario, load_scenario
from dualarm_sim.model.plant import AnalyticPlant
from dualarm_sim import json_text

EXAMPLES = [
    "python -m dualarm_sim.experiments.crosscheck -o out/crosscheck             # the table of docs/mujoco.md",
    "python -m dualarm_sim.experiments.crosscheck --timesteps 0.0002 --solref 0.002 --integrators RK4 --solimp hard",
]

#: Grasp impedance: MuJoCo's default solimp, and nearly rigid (d -> 1: no regularisation).
SOLIMP = {"default": (0.9, 0.95, 0.001, 0.5, 2.0), "hard": (0.9999, 0.9999, 0.001, 0.5, 2.0)}


def hold_torques(sc: Scenario) -> np.ndarray:
    """(k, 2) torques holding the object at rest at sc.initial.x with the squeeze F_Id (eq. 1)."""
    from dualarm_sim.model.arm import PlanarArm

    k, g = sc.k, sc.object.gravity
    out = np.zeros((k, 2))
    for i, a in enumerate(sc.arms):
        arm = PlanarArm(a, i, sc.sim.min_sin_elbow)
        arm.set_side(sc.reference.center[0] + arm.rx)
        q = arm.ik(sc.initial.x[0] + arm.rx, sc.initial.x[1] + arm.ry)
        F = np.array([sc.reference.F_Id[2 * i], sc.reference.F_Id[2 * i + 1] + sc.object.mass * g / k])
        out[i] = arm.gravity(q, g) + arm.jacobian(q).T @ F
    return out


def sequences(sc: Scenario, duration: float) -> dict[str, np.ndarray]:
    """The three torque sequences, each (n, k, 2) N*m, one row per period."""
    from dualarm_sim.simulation.simulator import simulate

    n, dt, k = int(round(duration / sc.sim.dt)), sc.sim.dt, sc.k
    t = np.arange(n) * dt
    phase = np.arange(2 * k).reshape(k, 2) * (2 * math.pi / (2 * k))
    sine = np.sin(2 * math.pi * 1.0 * t[:, None, None] + phase[None])
    ctrl = simulate(sc.replace(plant=sc.plant.replace(engine="analytic")), duration=duration).tau
    return {"fall": np.zeros((n, k, 2)), "hold_sine": hold_torques(sc)[None] + 1.0 * sine, "controller": ctrl}


def open_loop(plant, taus: np.ndarray, dt: float) -> dict:
    """Apply ``taus`` period by period; the object's position, joint angles and the period's wrench
    sample at each period's start, up to the end or the first period the engine cannot step."""
    xs, qs, Fs = [], [], []
    stopped = None
    for i, tau in enumerate(taus):
        try:
            m = plant.measure()
            F = plant.step(tau.tolist(), dt)
        except DualarmError as err:  # the analytic chain's workspace, or MuJoCo's non-finite state
            stopped = (i * dt, str(err).splitlines()[0])
            break
        xs.append(m.x)
        qs.append(m.q)
        Fs.append(F)
    return {"x": np.array(xs), "q": np.array(qs), "F_e": np.array(Fs), "stopped": stopped}


def differences(a: dict, b: dict) -> dict:
    """Largest differences over the periods both ran: object position (m), joint angle (rad), and
    per grasp the force (N)."""
    n = min(len(a["x"]), len(b["x"]))
    dF = np.linalg.norm(a["F_e"][:n] - b["F_e"][:n], axis=2).max(axis=0)
    return {"periods": n, "dx_m": float(np.linalg.norm(a["x"][:n] - b["x"][:n], axis=1).max()),
            "dq_rad": float(np.abs(np.angle(np.exp(1j * (a["q"][:n] - b["q"][:n])))).max()),  # mod 2 pi
            "dF_N": [float(v) for v in dF]}


def mujoco_scenario(sc: Scenario, timestep: float, solref: float, solimp: str, integrator: str) -> Scenario:
    return sc.with_overrides({"plant.engine": "mujoco", "plant.timestep": timestep,
                              "plant.solref_timeconst": solref, "plant.solimp": list(SOLIMP[solimp]),
                              "plant.integrator": integrator})


def crosscheck(sc: Scenario, duration: float, timesteps, solrefs, solimps, integrators, log=None) -> list[dict]:
    """One row per (sequence, engine setting): :func:`differences` against the analytic engine."""
    from dualarm_sim.model.mujoco import MujocoPlant

    rows = []
    for name, taus in sequences(sc, duration).items():
        ref = open_loop(AnalyticPlant(sc), taus, sc.sim.dt)
        fine = sc.with_overrides({"sim.substeps": 20 * sc.sim.substeps})
        rows.append({"sequence": name, "engine": f"analytic, {fine.sim.substeps} RK4 steps a period",
                     "stopped": ref["stopped"], **differences(ref, open_loop(AnalyticPlant(fine), taus, sc.sim.dt))})
        for integ in integrators:
            for h in timesteps:
                for tc in solrefs:
                    if tc < 2 * h:  # MuJoCo would clamp it to 2 h: the same as another row
                        continue
                    for imp in solimps:
                        w0 = time.perf_counter()
                        got = open_loop(MujocoPlant(mujoco_scenario(sc, h, tc, imp, integ)), taus, sc.sim.dt)
                        row = {"sequence": name, "engine": "mujoco", "integrator": integ, "timestep": h,
                               "solref": tc, "solimp": imp, "stopped": ref["stopped"] or got["stopped"],
                               "wall_s": time.perf_counter() - w0, **differences(ref, got)}
                        rows.append(row)
                        if log:
                            log(row)
    return rows


def table(rows: list[dict], dt: float) -> str:
    """The rows as a Markdown table."""
    out = ["| sequence | engine | integrator | timestep (s) | solref (s) | solimp | compared (s) "
           "| max \\|dx\\| (m) | max \\|dq\\| (rad) | max \\|dF_e\\| per grasp (N) |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        m = r["engine"] == "mujoco"
        out.append(f"| {r['sequence']} | {r['engine']} | {r.get('integrator', '') if m else ''} "
                   f"| {r['timestep']:g} | {r['solref']:g} | {r['solimp']} " if m else
                   f"| {r['sequence']} | {r['engine']} | | | | ")
        out[-1] += (f"| {r['periods'] * dt:.3f} | {r['dx_m']:.2e} | {r['dq_rad']:.2e} | "
                    + ", ".join(f"{v:.2e}" for v in r["dF_N"]) + " |")
    return "\n".join(out)


@cli.command
def main(argv=None) -> int:
    ap = cli.scenario_parser("python -m dualarm_sim.experiments.crosscheck", "The analytic engine and MuJoCo open "
                             "loop on the same torque sequences: object position, joint angles and grasp forces "
                             "compared.", EXAMPLES, ("crosscheck", "directory for crosscheck.md and crosscheck.json"),
                             (2.0, "seconds of each sequence"))
    ap.add_argument("--timesteps", type=float, nargs="+", default=[0.001, 0.0005, 0.0002, 0.0001], metavar="S")
    ap.add_argument("--solref", type=float, nargs="+", default=[0.02, 0.005, 0.002], metavar="S",
                    help="solref time constants of the grasps (MuJoCo's default is 0.02 s)")
    ap.add_argument("--solimp", nargs="+", default=["default", "hard"], choices=list(SOLIMP))
    ap.add_argument("--integrators", nargs="+", default=["RK4"], choices=["Euler", "RK4", "implicit", "implicitfast"])
    ap.add_argument("--no-friction", action="store_true", help="friction.viscous = friction.coulomb = 0 first "
                    "(MuJoCo's frictionloss is a soft constraint with stiction, ours sgn(v) with sgn(0) = 0)")
    args = ap.parse_args(argv)
    try:
        sc = load_scenario(args.scenario)
        if args.no_friction:
            sc = sc.with_overrides({"friction.viscous": 0.0, "friction.coulomb": 0.0})
        cli.output_dir(ap, args)
        rows = crosscheck(sc, args.duration, args.timesteps, args.solref, args.solimp, args.integrators,
                          log=lambda r: print(f"{r['sequence']:10s} {r['integrator']:12s} h={r['timestep']:g} "
                                              f"solref={r['solref']:g} {r['solimp']:7s} dx={r['dx_m']:.2e} m "
                                              f"dq={r['dq_rad']:.2e} rad dF={max(r['dF_N']):.2e} N "
                                              f"({r['wall_s']:.1f} s)", flush=True))
    except DualarmError as err:
        print(f"crosscheck: {err}", file=sys.stderr)
        return 2
    (args.output / "crosscheck.json").write_text(json_text.dumps(rows, indent=1))
    (args.output / "crosscheck.md").write_text(table(rows, sc.sim.dt) + "\n")
    print(table(rows, sc.sim.dt))
    print(cli.wrote("crosscheck", args.output))
    return 0


if __name__ == "__main__":
    sys.exit(main())
