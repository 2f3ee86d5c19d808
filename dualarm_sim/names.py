"""The names of the graph's named vectors, one home for the library and the ROS side.

``/joint_states`` and ``/joint_commands`` name each joint, the reference's F_Id windows and
``/controller/state`` name each entry; a recording is read back by these names (replay,
analysis), never by position.

>>> joint_names(2)
['arm1_joint1', 'arm1_joint2', 'arm2_joint1', 'arm2_joint2']
>>> e_FI_names(2)
['e_FI_arm1_fx', 'e_FI_arm1_fy', 'e_FI_arm2_fx', 'e_FI_arm2_fy']
"""

from __future__ import annotations

#: The first entries of /controller/state (its ``name`` and ``position`` fields).
CONTROLLER_STATE_FIELDS = ("e_x", "e_y", "s_x", "s_y", "F_hat_x", "F_hat_y", "tau_a_x", "tau_a_y", "x_d", "y_d")


def joint_names(k: int) -> list[str]:
    """``arm<i>_joint<j>`` for every joint of ``k`` arms (1-based, like the paper)."""
    return [f"arm{i + 1}_joint{j + 1}" for i in range(k) for j in range(2)]


def internal_force_names(k: int) -> list[str]:
    """``arm<i>_f<x|y>``: the components of F_Id (the reference's windows) per arm."""
    return [f"arm{i + 1}_f{c}" for i in range(k) for c in ("x", "y")]


def e_FI_names(k: int) -> list[str]:
    """The measured internal-force error e_FI = F_I - F_Id in ``/controller/state``."""
    return [f"e_FI_{n}" for n in internal_force_names(k)]


def controller_state_names(k: int) -> list[str]:
    """The names of /controller/state with ``k`` arms: e, s, F_hat, tau_a, x_d, then the
    measured internal-force error per arm, the commanded torques and the load estimate."""
    return (list(CONTROLLER_STATE_FIELDS) + e_FI_names(k)
            + [f"tau_{n}" for n in joint_names(k)] + ["load_hat_x", "load_hat_y"])
