"""Physics of the closed chain (eqs. 1-14): each test can fail if the model is wrong."""

import math

import numpy as np
import pytest

from dualarm_sim.model.arm import PlanarArm
from dualarm_sim.errors import WorkspaceError
from dualarm_sim.model.chain import MultiArmSystem, rk4_step
from dualarm_sim.params.scenario import ArmParams, FrictionParams

RNG = np.random.default_rng(20231)


def frictionless(sc, g=None):
    obj = sc.object if g is None else sc.object.replace(gravity=g)
    return MultiArmSystem(sc.arms, obj, FrictionParams(viscous=0.0, coulomb=0.0),
                          sc.sim.min_sin_elbow, sc.reference.center)


def workspace_points(n=40):
    """Object positions over the paper's workspace [0.5, 1.1]^2."""
    return RNG.uniform(0.5, 1.1, size=(n, 2))


def test_arm_mass_matrix_spd():
    arm = PlanarArm(ArmParams())
    for q in RNG.uniform(-math.pi, math.pi, size=(200, 2)):
        D = arm.mass_matrix(q)
        assert np.allclose(D, D.T)
        assert np.linalg.eigvalsh(D).min() > 0.0


def test_closed_chain_mass_matrix_spd(any_k):
    m = frictionless(any_k)
    for x in workspace_points():
        D, _, _ = m.closed_chain_matrices(x, (0.1, -0.2))
        assert np.allclose(D, D.T, atol=1e-12)
        assert np.linalg.eigvalsh(D).min() > 0.0


def test_Da_dot_minus_2Ca_is_skew(any_k):
    m = frictionless(any_k)
    h = 1e-6
    for x in workspace_points(20):
        v = RNG.uniform(-0.5, 0.5, size=2)
        Dp, _, _ = m.closed_chain_matrices(x + h * v, v)
        Dm, _, _ = m.closed_chain_matrices(x - h * v, v)
        Ddot = (Dp - Dm) / (2 * h)
        _, C, _ = m.closed_chain_matrices(x, v)
        N = Ddot - 2 * C
        assert np.abs(N + N.T).max() < 1e-6 * max(1.0, np.abs(N).max())
        # and the property is not trivially true: C itself is not skew-free
        assert np.abs(C).max() > 1e-3


def test_Ca_matrix_matches_joint_space_bias(paper):
    """C_a xdot from the matrix equals sum J^-T (C qdot - D J^-1 Jdot qdot) (eqs. 11-14)."""
    m = frictionless(paper)
    x, v = np.array([0.9, 0.7]), np.array([0.2, -0.3])
    _, C, _ = m.closed_chain_matrices(x, v)
    qs, qds = m.joint_state(x, v)
    total = np.zeros(2)
    for arm, q, qd in zip(m.arms, qs, qds):
        J, Jd = arm.jacobian(q), arm.jacobian_dot(q, qd)
        Ji = np.linalg.inv(J)
        total += Ji.T @ (arm.coriolis_matrix(q, qd) @ qd - arm.mass_matrix(q) @ Ji @ Jd @ qd)
    assert np.allclose(C @ v, total, rtol=1e-12, atol=1e-12)


def kkt_solution(m, x, v, tau):
    """Independent check: joint-space Lagrange dynamics with the grasp as constraints.

    Unknowns z = [qdd_1 .. qdd_k, xdd], lambda_i = force arm i applies to the object.
    D_i qdd_i + C_i qd_i + G_i + J_i^T lambda_i = tau_i ;  m_o xdd + G_o = sum lambda_i ;
    J_i qdd_i + Jdot_i qd_i = xdd.
    """
    k = m.k
    qs, qds = m.joint_state(x, v)
    nz = 2 * k + 2
    M = np.zeros((nz, nz))
    A = np.zeros((2 * k, nz))
    rhs_z = np.zeros(nz)
    rhs_c = np.zeros(2 * k)
    for i, (arm, q, qd) in enumerate(zip(m.arms, qs, qds)):
        sl = slice(2 * i, 2 * i + 2)
        M[sl, sl] = arm.mass_matrix(q)
        rhs_z[sl] = np.asarray(tau[i]) - arm.coriolis_matrix(q, qd) @ qd - arm.gravity(q, m.g)
        A[sl, sl] = arm.jacobian(q)
        A[sl, 2 * k:] = -np.eye(2)
        rhs_c[sl] = -arm.jacobian_dot(q, qd) @ qd
    M[2 * k:, 2 * k:] = m.m_o * np.eye(2)
    rhs_z[2 * k:] = [0.0, -m.m_o * m.g]
    # The constraint force enters as A^T lam, so lam_i = F_e_i (the force on the object).
    K = np.block([[M, A.T], [A, np.zeros((2 * k, 2 * k))]])
    sol = np.linalg.solve(K, np.concatenate([rhs_z, rhs_c]))
    xdd = sol[2 * k:nz]
    lam = sol[nz:]
    return xdd, lam.reshape(k, 2)


def test_object_obeys_newton_and_matches_lagrange(any_k):
    m = frictionless(any_k)
    for x in workspace_points(15):
        v = RNG.uniform(-0.4, 0.4, size=2)
        tau = RNG.uniform(-20, 20, size=(m.k, 2))
        xdd, F_e = m.accel_and_forces(x, v, [tuple(t) for t in tau])
        F_e = np.array(F_e)
        # Newton (eqs. 5-6): m_o xdd + G_o = sum J_oi^T F_ei, with J_oi = I.
        lhs = m.m_o * np.asarray(xdd) + np.array([0.0, m.m_o * m.g])
        assert np.abs(lhs - F_e.sum(axis=0)).max() < 1e-9
        xdd_kkt, F_kkt = kkt_solution(m, x, v, tau)
        assert np.abs(np.asarray(xdd) - xdd_kkt).max() < 1e-9
        assert np.abs(F_e - F_kkt).max() < 1e-9


def test_internal_force_in_null_space_of_JoT(any_k):
    m = MultiArmSystem.from_scenario(any_k)
    for x in workspace_points(20):
        tau = RNG.uniform(-50, 50, size=(m.k, 2))
        _, F_e = m.accel_and_forces(x, (0.3, -0.1), [tuple(t) for t in tau])
        F_I = np.asarray(m.internal_force(F_e)).reshape(m.k, 2)
        assert np.abs(F_I.sum(axis=0)).max() < 1e-12            # J_o^T F_I = 0
        F_o = np.asarray(F_e).sum(axis=0)                        # eq. (7) recomposes F_e
        assert np.allclose(F_I + F_o / m.k, F_e, atol=1e-12)
        assert np.abs(F_I).max() > 1e-3                          # not trivially zero


def test_fk_of_ik_is_identity():
    for elbow in ("up", "down"):
        arm = PlanarArm(ArmParams(base=(0.3, -0.2), link_lengths=(0.9, 0.7), elbow=elbow))
        for p in RNG.uniform(-1.0, 1.4, size=(300, 2)):
            d = math.hypot(p[0] - 0.3, p[1] + 0.2)
            if not (0.25 < d < 1.55):
                continue
            q = arm.ik(*p)
            assert np.allclose(arm.fk(*q), p, atol=1e-12)
            assert np.allclose(arm._fk_trig(arm.ik_trig(*p)), p, atol=1e-12)


def test_elbow_branch_is_respected(paper):
    m = MultiArmSystem.from_scenario(paper)
    for arm in m.arms:
        p = (0.8 + arm.rx, 0.8 + arm.ry)
        q1, q2 = arm.ik(*p)
        ex, ey = arm.bx + math.cos(q1), arm.by + math.sin(q1)
        # elbow "up": above the line from base to grasp
        cross = (p[0] - arm.bx) * (ey - arm.by) - (p[1] - arm.by) * (ex - arm.bx)
        assert (cross > 0) == (p[0] > arm.bx)


def _energy_drift(m, x, v, duration, h=1e-4):
    E0 = m.energy(x, v)
    zero = [(0.0, 0.0)] * m.k
    worst = 0.0
    for step in range(int(round(duration / h))):
        x, v, _ = rk4_step(m, x, v, zero, h)
        if step % 50 == 0:
            worst = max(worst, abs(m.energy(x, v) - E0) / abs(E0))
    return worst, x, v


def test_energy_conserved_in_free_fall_with_gravity(any_k):
    m = frictionless(any_k)
    worst, x, _ = _energy_drift(m, (0.8, 0.8), (0.0, 0.0), 0.5)
    assert worst <= 1e-9
    assert x[1] < 0.5  # it really fell


def test_free_fall_ends_with_clear_workspace_error(any_k):
    m = frictionless(any_k)
    x, v = (0.8, 0.8), (0.0, 0.0)
    zero = [(0.0, 0.0)] * m.k
    with pytest.raises(WorkspaceError, match=r"arm \d .* point .* reach \[") as info:
        for step in range(int(1.5 / 1e-4)):
            x, v, _ = rk4_step(m, x, v, zero, 1e-4)
            assert all(math.isfinite(c) for c in (*x, *v))
    err = info.value
    arm = m.arms[err.arm]
    assert len(err.point) == 2 and err.reach == (arm.r_min, arm.r_max)
    assert step * 1e-4 < 1.3  # leaves the workspace within about a second


def test_energy_conserved_without_gravity(any_k):
    m = frictionless(any_k, g=0.0)
    worst, x, _ = _energy_drift(m, (0.8, 0.8), (0.05, -0.03), 5.0, h=5e-4)
    assert worst <= 1e-9
    assert abs(x[0] - 0.8) > 1e-3  # it moved


@pytest.mark.parametrize("space", ["object", "joint"])
def test_friction_only_dissipates(paper, space):
    fr = FrictionParams(space=space, viscous=0.1, coulomb=0.1, smoothing=0.01)
    m = MultiArmSystem(paper.arms, paper.object.replace(gravity=0.0), fr)
    x, v = (0.8, 0.8), (0.2, -0.1)
    E = [m.energy(x, v)]
    for _ in range(500):
        x, v, _ = rk4_step(m, x, v, [(0.0, 0.0)] * 2, 1e-3)
        E.append(m.energy(x, v))
    assert np.all(np.diff(E) <= 1e-12)
    assert E[-1] < 0.9 * E[0]


def test_unreachable_point_names_arm_point_and_reach(paper):
    m = MultiArmSystem.from_scenario(paper)
    with pytest.raises(WorkspaceError, match=r"arm 2 .*cannot reach point \(-0\.2000, 1\.2000\).*"
                                             r"distance 2\.1633 m, reach \[0\.000, 2\.000\]"):
        m.check_reachable((-0.4, 1.2))
    with pytest.raises(WorkspaceError, match="arm 1"):
        m.check_reachable((float("nan"), 0.8))


def test_singular_configuration_is_an_error():
    arm = PlanarArm(ArmParams(base=(0.0, 0.0)), index=0, min_sin_elbow=1e-3)
    with pytest.raises(WorkspaceError, match="singular"):
        arm.ik(2.0 - 1e-9, 0.0)


def test_singular_measured_joints_are_an_error(paper):
    """The controller's terms from measured joints refuse a stretched-out elbow (det J ~ 0)."""
    m = MultiArmSystem.from_scenario(paper)
    qs, qds = m.joint_state((0.8, 0.8), (0.0, 0.0))
    qs[1] = (0.3, 0.0)  # q2 = 0: the arm is straight
    with pytest.raises(WorkspaceError, match=r"arm 2 .* is singular at point"):
        m.terms_from_joints(qs, qds)


def test_compiled_kernels_match_their_python_form(any_k):
    """With numba, the plant's kernels are compiled from the same source that runs as
    Python without it: both forms give the same numbers (a compilation that reordered or
    fused the arithmetic would show here)."""
    from dualarm_sim import jit
    from dualarm_sim.model import chain_kernels as model
    if not jit.ENABLED:
        pytest.skip(f"compiled kernels are off: {jit.REASON}")
    m = MultiArmSystem.from_scenario(any_k)
    arms, m_o, g, frj, fro = m._kargs
    fro = (1.0, 0.3, 0.2, 0.0)  # object friction on, sign form
    frj = (1.0, 0.2, 0.1, 0.05)  # and joint friction, smooth form
    n = 4 + 11 * m.k
    for x in workspace_points(10):
        v = tuple(RNG.uniform(-0.3, 0.3, 2))
        tau = tuple(RNG.uniform(-20.0, 20.0, 2 * m.k))
        out_c, out_p = np.zeros(n), [0.0] * n
        for substeps in (1, 3):
            args = (arms, m_o, g, frj, fro, x[0], x[1], v[0], v[1], tau, 1e-3, substeps)
            assert model.closed_chain_step(*args, out_c) == jit.python_form(model.closed_chain_step)(*args, out_p)
            np.testing.assert_allclose(out_c[:4 + 6 * m.k], out_p[:4 + 6 * m.k], rtol=1e-13, atol=1e-13)
        qs, qds = m._joints(out_c.tolist(), 4 + 2 * m.k)
        qs, qds = tuple(qs), tuple(qds)
        t_c, t_p = np.zeros(20 * m.k), [0.0] * (20 * m.k)
        assert (model.closed_chain_object_terms(arms, g, frj, qs, qds, t_c)
                == jit.python_form(model.closed_chain_object_terms)(arms, g, frj, qs, qds, t_p) == -1)
        np.testing.assert_allclose(t_c, t_p, rtol=1e-13, atol=1e-13)


def test_python_kernels_beside_compiled_ones_agree(any_k):
    """A system built with compiled=False (what the ROS nodes use) next to a compiled one:
    the same step, joint state and model terms."""
    a = MultiArmSystem.from_scenario(any_k, compiled=False)
    b = MultiArmSystem.from_scenario(any_k)
    assert not a.compiled
    x, v = (0.8, 0.85), (0.1, -0.05)
    tau = [tuple(t) for t in RNG.uniform(-10.0, 10.0, (a.k, 2))]
    ra, rb = a.advance(x, v, tau, 1e-3, 2), b.advance(x, v, tau, 1e-3, 2)
    for pa, pb in zip(ra, rb):
        np.testing.assert_allclose(np.array(pa, float), np.array(pb, float), rtol=1e-13, atol=1e-13)
    qs, qds = ra[3], ra[4]
    np.testing.assert_allclose(a.terms_from_joints(qs, qds), b.terms_from_joints(qs, qds), rtol=1e-13, atol=1e-13)
