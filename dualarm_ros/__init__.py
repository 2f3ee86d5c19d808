"""dualarm_ros: the dualarm_sim model and controller as a ROS 2 Jazzy graph.

Nodes (each runnable alone with ``python -m dualarm_ros.<node> --ros-args ...``):
``plant``, ``controller``, ``reference``; the launcher ``run_all``; tools ``topic``.
Only standard message types are used, so a full ROS 2 install sees the same graph.
"""
