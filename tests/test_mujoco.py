"""MuJoCo as the plant: the MJCF of the cell, the wrench's sign and frame, a user's MJCF, physics.

Skipped where MuJoCo (the extra dualarm[mujoco]) is not installed.
"""

import math

import numpy as np
import pytest

from dualarm_sim import ParameterError, load_scenario
from dualarm_sim.export import main as export_main
from dualarm_sim.model.mjcf import cell_xml
from dualarm_sim.model.engines import make_plant
from dualarm_sim.model.plant import AnalyticPlant

mujoco = pytest.importorskip("mujoco")
from dualarm_sim.model.mujoco import MujocoPlant  # noqa: E402

# Near-rigid grasps (impedance d -> 1): MuJoCo's instantaneous constraint force tends to the
# rigid one; with its default d = 0.9 the force is about 1/(1 + (1 - d)/d) of it (regularised).
HARD = {"plant.solimp": [0.9999, 0.9999, 0.001, 0.5, 2.0]}
NO_FRICTION = {"friction.viscous": 0.0, "friction.coulomb": 0.0}


@pytest.mark.parametrize("name", ["paper", "three_arms"])
def test_the_mjcf_is_the_cell_of_the_scenario(name, tmp_path):
    sc = load_scenario(name)
    assert export_main(["mjcf", "--scenario", name, "-o", str(tmp_path)]) == 0
    out = tmp_path / "cell.xml"
    m = mujoco.MjModel.from_xml_path(str(out))
    k = sc.k
    assert (m.nq, m.nv, m.neq) == (2 * k + 2, 2 * k + 2, k)
    assert all(m.eq_type[i] == mujoco.mjtEq.mjEQ_CONNECT for i in range(k))
    assert np.allclose(m.opt.gravity, [0.0, -sc.object.gravity, 0.0])
    total = sum(sum(a.link_masses) for a in sc.arms) + sc.object.mass
    assert mujoco.mj_getTotalmass(m) == pytest.approx(total)
    # Each grasp closes at the initial state, with the scenario's bases and links.
    plant = MujocoPlant(sc, xml=out.read_text())
    assert plant.constraint_violation() < 1e-12
    d = plant.data
    for i, arm in enumerate(sc.arms, start=1):
        b = d.xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"arm{i}_link1")][:2]
        assert np.allclose(b, arm.base)
        e = d.xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"arm{i}_link2")][:2]
        assert math.dist(b, e) == pytest.approx(arm.link_lengths[0])
        g = d.site_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"arm{i}_grasp")][:2]
        assert np.allclose(g, np.add(sc.initial.x, arm.grasp_offset))


@pytest.mark.parametrize("name", ["paper", "three_arms"])
def test_the_wrench_has_the_analytic_sign_and_frame_on_the_same_state(name):
    sc = load_scenario(name).with_overrides({**HARD, **NO_FRICTION, "initial.xdot": [0.2, -0.1]})
    a, m = AnalyticPlant(sc), MujocoPlant(sc)
    rng = np.random.default_rng(3)
    for tau in ([(0.0, 0.0)] * sc.k, rng.uniform(-8, 8, (sc.k, 2)).tolist()):
        Fa, Fm = a.step(tau, sc.sim.dt), m.step(tau, sc.sim.dt)
        assert np.allclose(Fm, Fa, rtol=0, atol=2e-3 * np.abs(Fa).max()), (Fa, Fm)
        a.reset(sc.initial.x, sc.initial.xdot)
        m.reset(sc.initial.x, sc.initial.xdot)


def test_newton_holds_for_the_object_with_the_mujoco_wrenches():
    """m_o xddot = sum F_e - m_o g (no friction): the wrenches are the forces on the object."""
    sc = load_scenario("paper").with_overrides(NO_FRICTION)
    m = MujocoPlant(sc)
    tau = [(20.0, 4.0), (-18.0, -3.0)]
    m.step(tau, sc.sim.dt)
    d = m.data
    mujoco.mj_forward(m.model, d)
    F = np.sum(m._wrenches(), axis=0)
    acc = d.qacc[m._vo_adr]
    assert F == pytest.approx(sc.object.mass * (acc + [0.0, sc.object.gravity]), rel=1e-9, abs=1e-9)


def test_energy_is_kept_without_friction_and_the_grasps_hold():
    sc = load_scenario("paper").with_overrides({**NO_FRICTION, "plant.solref_dampratio": 1.0})
    m = MujocoPlant(sc)
    e0 = m.energy()
    worst = 0.0
    for _ in range(300):  # 0.3 s falling with no torque
        m.step([(0.0, 0.0)] * 2, sc.sim.dt)
        worst = max(worst, abs(m.energy() - e0))
    assert m.measure().x[1] < sc.initial.x[1] - 0.05  # it fell
    # The soft grasp dissipates (solref's damping) and stores a little: bounded, small against
    # the 0.3 s fall's exchange of kinetic and potential energy.
    fall = m.measure()
    ke = 0.5 * sc.object.mass * (fall.xd[0] ** 2 + fall.xd[1] ** 2)
    assert worst < 0.02 * ke
    assert m.max_violation < 2e-3


def test_a_users_mjcf_is_the_plant_and_its_names_are_checked(tmp_path):
    sc = load_scenario("paper")
    xml = cell_xml(sc).replace('mass="2.0"', 'mass="3.0"')  # the user's heavier object
    path = tmp_path / "mine.xml"
    path.write_text(xml)
    mine = make_plant(sc.with_overrides({"plant.engine": "mujoco", "plant.mjcf": str(path)}))
    ours = make_plant(sc.with_overrides({"plant.engine": "mujoco"}))
    for _ in range(50):
        mine.step([(0.0, 0.0)] * 2, 0.001)
        ours.step([(0.0, 0.0)] * 2, 0.001)
    assert mine.measure().x[1] != ours.measure().x[1]  # its physics, not ours
    path.write_text(xml.replace('name="grasp2"', 'name="hold2"'))
    with pytest.raises(ParameterError, match="has no equality named 'grasp2'"):
        make_plant(sc.with_overrides({"plant.engine": "mujoco", "plant.mjcf": str(path)}))
    path.write_text("<mujoco><worldbody>")
    with pytest.raises(ParameterError, match="is not a MuJoCo model"):
        make_plant(sc.with_overrides({"plant.engine": "mujoco", "plant.mjcf": str(path)}))


def test_a_users_mjcf_with_a_heavier_link_runs_closed_loop_and_reports_the_grasps(tmp_path, capsys):
    """The user's experiment: export the cell, make one link heavier, run the controller on it
    (its model keeps the scenario's link), and the run differs from the one on the model's
    own cell, with the grasps' violation in its summary."""
    import json

    from dualarm_sim.run import main as run_main

    assert export_main(["mjcf", "--scenario", "paper", "-o", str(tmp_path / "export")]) == 0
    cell = tmp_path / "export" / "cell.xml"
    xml = cell.read_text()
    link = xml.index('<body name="arm1_link2"')
    mine = tmp_path / "heavier.xml"  # arm 1's distal link: 1.0 -> 1.5 kg
    mine.write_text(xml[:link] + xml[link:].replace('mass="1.0"', 'mass="1.5"', 1))
    runs = {}
    for name, path in (("model", cell), ("heavier", mine)):
        out = tmp_path / name
        assert run_main(["--set", "plant.engine=mujoco", "--set", f"plant.mjcf={path}", "--duration", "1.2",
                         "--no-figures", "-o", str(out)]) == 0
        runs[name] = json.loads((out / "summary.json").read_text())
    assert "grasp violation   max" in capsys.readouterr().out
    model, heavier = runs["model"], runs["heavier"]
    assert heavier["engine"] == "mujoco" and not heavier["diverged"]
    assert 0.0 < heavier["constraint_violation_max_m"] < 1e-6 and heavier["constraint_violation_end_m"] >= 0.0
    # the unmodelled 0.5 kg: the run differs from the run on the exported cell itself
    assert heavier["mse"][1] > 100 * model["mse"][1]  # measured 1.9e-5 against 1.3e-10 m^2 at t = 1 s
    assert heavier["effort_rms_Nm"] > model["effort_rms_Nm"]


# The open-loop agreement at the documented settings (the plant.* defaults), without friction
# (docs/mujoco.md: with it, MuJoCo's frictionloss is not our sgn(v), which sets a floor of
# about 1 mm on hold_sine), over the 2 s of each sequence. Measured here (RK4 at
# 0.2 ms, solref 0.002 s, solimp 0.9999): fall 1.3e-7 m (compared to 0.56 s, the analytic
# chain's singularity), hold_sine 8.1e-8 m and 1.3e-3 N, controller 8.7e-8 m and 2.0e-3 N.
# Bounds: about 5x those.
@pytest.mark.parametrize("sequence, dx, dF", [("hold_sine", 4e-7, 7e-3), ("controller", 4e-7, 1e-2),
                                               ("fall", 7e-7, None)])
def test_the_engines_agree_open_loop_at_the_documented_settings(sequence, dx, dF):
    from dualarm_sim.experiments.crosscheck import differences, open_loop, sequences

    sc = load_scenario("paper").with_overrides({**NO_FRICTION, "plant.engine": "mujoco"})
    taus = sequences(sc, 2.0)[sequence]
    ref = open_loop(AnalyticPlant(sc), taus, sc.sim.dt)
    got = open_loop(MujocoPlant(sc), taus, sc.sim.dt)
    d = differences(ref, got)
    assert d["periods"] == (len(taus) if sequence != "fall" else len(ref["x"])) and got["stopped"] is None
    assert d["dx_m"] < dx
    if dF is not None:  # the fall ends at a singularity, where the rigid forces grow without bound
        assert max(d["dF_N"]) < dF


def test_mujocos_default_grasp_impedance_is_what_makes_them_differ():
    """solimp 0.9 regularises the grasp: the instantaneous force falls short, the object sags."""
    from dualarm_sim.experiments.crosscheck import SOLIMP, differences, open_loop, sequences

    sc = load_scenario("paper").with_overrides({**NO_FRICTION, "plant.engine": "mujoco"})
    taus = sequences(sc, 0.5)["hold_sine"]
    ref = open_loop(AnalyticPlant(sc), taus, sc.sim.dt)
    hard = differences(ref, open_loop(MujocoPlant(sc), taus, sc.sim.dt))
    soft = differences(ref, open_loop(MujocoPlant(sc.with_overrides({"plant.solimp": list(SOLIMP["default"])})),
                                      taus, sc.sim.dt))
    assert soft["dx_m"] > 100 * hard["dx_m"] and max(soft["dF_N"]) > 100 * max(hard["dF_N"])


def test_on_soft_grasps_the_error_is_the_sag_the_encoders_cannot_see():
    """docs/mujoco.md: with MuJoCo's own grasp impedance the claim is missed on x2 by a steady
    offset: the controller regulates the object as the joint encoders place it (at the end
    effectors) onto the reference, and the object hangs below them on the soft grasps. At the
    near-rigid defaults the offset is gone."""
    from dualarm_sim.experiments.crosscheck import mujoco_scenario
    from dualarm_sim.model.chain import MultiArmSystem
    from dualarm_sim.model.sensing import object_state_from_joints
    from dualarm_sim.simulation.simulator import simulate

    paper = load_scenario("paper")
    offsets = {}
    for imp, tc in (("default", 0.02), ("hard", 0.002)):
        sc = mujoco_scenario(paper, 0.001, tc, imp, "implicitfast")
        r = simulate(sc, duration=2.0)
        geometry = MultiArmSystem.from_scenario(sc, compiled=False)
        after = np.flatnonzero(r.t >= 1.0)
        seen = np.array([object_state_from_joints(geometry, r.q[n], r.qd[n])[0] for n in after])
        sag = (r.x[after] - seen).mean(axis=0)  # where the object is, less where the encoders put it
        e = r.e[after].mean(axis=0)
        e_seen = (seen - r.x_d[after]).mean(axis=0)
        offsets[imp] = (sag, e, e_seen)
    sag, e, e_seen = offsets["default"]
    # measured over 1-2 s: sag -0.29 mm in y, e2 -0.27 mm, the y error the controller sees 2.5e-5 m;
    # near-rigid: sag 1.8e-7 m, e2 2.3e-5 m
    assert sag[1] < -1.5e-4 and e[1] < -1.5e-4
    assert abs(e_seen[1]) < 0.25 * abs(e[1])  # it regulates what it sees; the sag is the rest
    hard_sag, hard_e, _ = offsets["hard"]
    assert abs(hard_sag[1]) < 1e-6 and abs(hard_e[1]) < 0.25 * abs(e[1])


def test_export_refuses_a_bad_setting_in_one_line_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "export"
    assert export_main(["mjcf", "--scenario", "paper", "--set", "plant.solref_timeconst=-0.01", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "plant.solref_timeconst = -0.01" in err[0] and "(0, 1] s" in err[0]
    assert not (out / "cell.xml").exists()
    # a setting that is valid goes into the file MuJoCo reads
    assert export_main(["mjcf", "--scenario", "paper", "--set", "plant.solref_timeconst=0.02", "-o", str(out)]) == 0
    out = out / "cell.xml"
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.eq_solref[0][0] == pytest.approx(0.02)
