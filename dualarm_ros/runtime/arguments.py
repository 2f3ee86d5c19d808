"""A process's command line cut in two: its own arguments and rclpy's (``--ros-args ...``).

The one split every command and node of ``dualarm_ros`` uses, rcl's rule written without
rclpy (a tool splits before rclpy loads): ``--ros-args`` starts the ROS arguments, ``--``
ends them, and another ``--ros-args`` starts more.
"""

from __future__ import annotations

import sys


def split_ros_args(argv=None) -> tuple[list[str], list[str]]:
    """``argv`` (default ``sys.argv[1:]``) as (the command's own arguments, rclpy's).

    >>> split_ros_args(["echo", "/t", "--ros-args", "-r", "__ns:=/a"])
    (['echo', '/t'], ['--ros-args', '-r', '__ns:=/a'])
    >>> split_ros_args(["bag", "--ros-args", "-p", "a:=1", "--", "-v"])
    (['bag', '-v'], ['--ros-args', '-p', 'a:=1'])
    """
    ours, ros, inside = [], [], False
    for arg in (sys.argv[1:] if argv is None else argv):
        if arg == "--ros-args":
            inside = True
            ros.append(arg)
        elif inside and arg == "--":
            inside = False
        elif inside:
            ros.append(arg)
        else:
            ours.append(arg)
    return ours, ros


def malformed_param_args(argv) -> str | None:
    """The message for a ``-p NAME`` without ``:=VALUE`` in ``argv``'s ROS arguments, or None
    (rcl's own is a lexer error over two lines)."""
    argv = list(argv or [])
    for i, tok in enumerate(argv[:-1]):
        if tok in ("-p", "--param") and ":=" not in argv[i + 1]:
            return f"-p {argv[i + 1]!r} has no ':=': allowed -p NAME:=VALUE, e.g. -p controller.K_I:=0.5"
    if argv and argv[-1] in ("-p", "--param"):
        return f"{argv[-1]} without NAME:=VALUE: allowed -p NAME:=VALUE, e.g. -p controller.K_I:=0.5"
    return None
