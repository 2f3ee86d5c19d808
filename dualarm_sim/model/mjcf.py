"""The cell of a scenario as MJCF, MuJoCo's model format: k planar arms, the object, the grasps.

The model is the one :mod:`dualarm_sim.model.chain` integrates (eqs. 1-14, paper sec. 4), written
for an engine that did not derive it:

- the plane is MuJoCo's x-y plane, gravity ``(0, -g, 0)``; every joint turns about z;
- arm i (counted from 1): body ``arm<i>_link1`` at its base with hinge ``arm<i>_q1`` (q1
  from the world x axis, as the paper's), body ``arm<i>_link2`` at the elbow with hinge
  ``arm<i>_q2`` (relative to link 1); each link's point mass at its distal end, and the
  site ``arm<i>_grasp`` at the end effector;
- the object, body ``object``: a point mass m_o on two slides ``object_x``, ``object_y``
  (it does not turn, as in our model), with the site ``object_grasp<i>`` at r_OG_i;
- grasp i: the equality ``grasp<i>``, a ``connect`` of ``arm<i>_grasp`` to ``object_grasp<i>``
  (a point contact that carries force, no moment, as the F/T wrench of ``/arm<i>/wrench``),
  soft as MuJoCo's constraints are, with ``plant.solref_*`` and ``plant.solimp``;
- friction b v + c sgn(v) (``friction.*``) as MuJoCo's joint ``damping`` b and
  ``frictionloss`` c on the object's slides (``friction.space: object``) or on every hinge
  (``joint``). MuJoCo's dry friction is a soft constraint of its own, not sgn(v), and has no
  tanh form: ``friction.smoothing`` is not modelled;
- no contacts (our model has none: the links may cross), no actuators (the torques enter as
  generalized forces on the hinges, ``qfrc_applied``).

A point mass has no rotational inertia, which MuJoCo refuses: each gets that of a 0.1 mm
sphere, a relative change of the mass matrix near 1e-8.

A user's own MJCF can be the plant (``plant.mjcf``) when it names the joints, sites and
equalities as above; anything else in it (more bodies, other constraints) is the user's.

>>> from dualarm_sim import load_scenario
>>> xml = cell_xml(load_scenario("paper"))
>>> xml.count("<connect"), xml.count('type="hinge"'), 'gravity="0 -9.8 0"' in xml
(2, 4, True)
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

from dualarm_sim.params.scenario import Scenario

#: Radius (m) of the sphere whose inertia each point mass gets (MuJoCo needs one).
POINT_RADIUS = 1e-4


def joint_names(k: int) -> list[str]:
    """The arms' hinges in the order of the stacked torque tau: arm1_q1, arm1_q2, arm2_q1, ..."""
    return [f"arm{i}_q{j}" for i in range(1, k + 1) for j in (1, 2)]


def _f(v: float) -> str:
    return repr(float(v))


def _vec(*vs) -> str:
    return " ".join(_f(v) for v in vs)


def _point_mass(m: float, pos) -> str:
    inertia = 0.4 * m * POINT_RADIUS ** 2
    return f'<inertial pos="{_vec(*pos, 0.0)}" mass="{_f(m)}" diaginertia="{_vec(inertia, inertia, inertia)}"/>'


def cell_xml(sc: Scenario) -> str:
    """The MJCF text of the scenario's cell (module docstring: names, frames, what is modelled)."""
    p, fr = sc.plant, sc.friction
    joint_fr = fr.space == "joint"
    fr_attr = f'damping="{_f(fr.viscous)}" frictionloss="{_f(fr.coulomb)}"'
    hinge_fr = fr_attr if joint_fr else 'damping="0" frictionloss="0"'
    slide_fr = 'damping="0" frictionloss="0"' if joint_fr else fr_attr
    soft = (f'solref="{_vec(p.solref_timeconst, p.solref_dampratio)}" '
            f'solimp="{_vec(*p.solimp)}"')
    x0 = sc.initial.x
    lines = [f"<!-- dualarm cell of scenario {sc.name!r}, k = {sc.k} arms: python -m dualarm_sim.export mjcf -->",
             f"<mujoco model={quoteattr('dualarm_' + sc.name)}>",
             '  <compiler angle="radian" inertiafromgeom="false"/>',
             f'  <option timestep="{_f(p.timestep)}" integrator="{p.integrator}" '
             f'gravity="0 {_f(-sc.object.gravity)} 0">',
             '    <flag contact="disable" energy="enable"/>',
             "  </option>",
             '  <visual><global azimuth="90" elevation="-89"/></visual>',
             "  <default>",
             '    <geom contype="0" conaffinity="0" rgba="0.3 0.5 0.8 1"/>',
             '    <joint axis="0 0 1" limited="false" armature="0"/>',
             "  </default>",
             "  <worldbody>",
             f'    <light pos="{_vec(x0[0], x0[1], 5.0)}" dir="0 0 -1"/>']
    for i, arm in enumerate(sc.arms, start=1):
        l1, l2 = arm.link_lengths
        m1, m2 = arm.link_masses
        bx, by = arm.base
        lines += [f'    <body name="arm{i}_link1" pos="{_vec(bx, by, 0.0)}">',
                  f'      <joint name="arm{i}_q1" type="hinge" {hinge_fr}/>',
                  f"      {_point_mass(m1, (l1, 0.0))}",
                  f'      <geom type="capsule" size="0.02" fromto="0 0 0 {_f(l1)} 0 0"/>',
                  f'      <body name="arm{i}_link2" pos="{_vec(l1, 0.0, 0.0)}">',
                  f'        <joint name="arm{i}_q2" type="hinge" {hinge_fr}/>',
                  f"        {_point_mass(m2, (l2, 0.0))}",
                  f'        <geom type="capsule" size="0.015" fromto="0 0 0 {_f(l2)} 0 0"/>',
                  f'        <site name="arm{i}_grasp" pos="{_vec(l2, 0.0, 0.0)}" size="0.02"/>',
                  "      </body>",
                  "    </body>"]
    lines += ['    <body name="object" pos="0 0 0">',
              f'      <joint name="object_x" type="slide" axis="1 0 0" {slide_fr}/>',
              f'      <joint name="object_y" type="slide" axis="0 1 0" {slide_fr}/>',
              f"      {_point_mass(sc.object.mass, (0.0, 0.0))}",
              '      <geom type="sphere" size="0.05" rgba="0.9 0.6 0.2 1"/>']
    for i, arm in enumerate(sc.arms, start=1):
        rx, ry = arm.grasp_offset
        lines.append(f'      <site name="object_grasp{i}" pos="{_vec(rx, ry, 0.0)}" size="0.015"/>')
    lines += ["    </body>", "  </worldbody>", "  <equality>"]
    for i in range(1, sc.k + 1):
        lines.append(f'    <connect name="grasp{i}" site1="arm{i}_grasp" site2="object_grasp{i}" {soft}/>')
    lines += ["  </equality>", "</mujoco>", ""]
    return "\n".join(lines)
