"""The text of the msg_docs/ pages, one per topic (the echo examples are captured live).

``python -m dualarm_ros.docgen --capture`` runs the graph on the sim clock, captures one
message per topic with ``python -m dualarm_ros.topic echo --once`` and writes the pages.
"""

QOS_STREAM = "reliable, volatile, keep last 300, i.e. 0.3 s at 1 kHz for reliable repair after a stall (compatible with the defaults of `ros2 topic echo`, `ros2 topic hz` and `ros2 bag record`); on the sim clock keep all, so a keep-all reader (the recorder, run_all's monitor) that falls behind loses nothing: the graph waits for it"
QOS_LATCHED = "reliable, transient local, keep last ceil(horizon / period) + 2 = 12 (a late subscriber still gets every knot ahead of now; `ros2 topic echo` adapts to it)"

TOPICS = {
    "/joint_states": dict(
        type="sensor_msgs/msg/JointState", pub="plant", sub="controller, run_all (monitor), recorder",
        rate="1 kHz (one message per plant period); on the wall clock the same messages also go out on /joint_states_throttle at graph.throttle_rate (30 Hz of plant time), for the viz node and any observer that needs no more", qos=QOS_STREAM,
        units="rad, rad/s, N*m; joint angle q1 from the world x axis, q2 relative to link 1",
        fields=[("header.stamp", "plant time of the state (sim clock: /clock time; wall clock: epoch + k dt)"),
                ("header.frame_id", "empty"),
                ("name", "`arm<i>_joint<j>`, arms and joints numbered from 1"),
                ("position", "joint angles q from inverse kinematics of the object state (the grasp constraint holds exactly)"),
                ("velocity", "joint rates qdot = J^-1 xdot (eq. 11)"),
                ("effort", "the torque actually applied over the period that ended at the stamp (command, or safe hold)")]),
    "/arm1/wrench": dict(
        type="geometry_msgs/msg/WrenchStamped", pub="plant", sub="controller (its F/T input), recorder",
        rate="1 kHz; on the wall clock the same messages also go out on /arm<i>/wrench_throttle at graph.throttle_rate (30 Hz of plant time)", qos=QOS_STREAM, title="/arm<i>/wrench",
        units="N, N*m; frame `world` (axes of the world frame, applied at the grasp point)",
        fields=[("header.stamp", "the time the sample was taken: the start of a period, right after that period's command took effect; it reaches the controller one period later, like a real F/T sensor (as ros2_control's force_torque_sensor_broadcaster publishes it)"),
                ("header.frame_id", "`world`"),
                ("wrench.force", "force end effector i applies to the object, F_e_i of eq. (1); z is 0"),
                ("wrench.torque", "zero: point contact, planar")]),
    "/object/state": dict(
        type="nav_msgs/msg/Odometry", pub="plant", sub="run_all (monitor), recorder, RViz/Foxglove",
        rate="1 kHz", qos=QOS_STREAM, units="m, m/s; frame `world`, child frame `object`",
        fields=[("header.stamp", "plant time, same as /joint_states"),
                ("pose.pose.position", "object position x (z = 0); orientation is identity (a point mass)"),
                ("twist.twist.linear", "object velocity xdot"),
                ("covariances", "zero (ground truth from the simulator)")]),
    "/joint_commands": dict(
        type="sensor_msgs/msg/JointState", pub="controller", sub="plant",
        rate="1 kHz (one per state)", qos=QOS_STREAM, units="N*m",
        fields=[("header.stamp", "the stamp of the /joint_states message the command answers: the plant measures state-to-command latency from it and steps lockstep on it"),
                ("name", "`arm<i>_joint<j>`; any order is accepted, unknown names are rejected"),
                ("effort", "joint torques tau (eq. 25); position and velocity are empty")]),
    "/effort_controller/commands": dict(
        type="std_msgs/msg/Float64MultiArray", pub="controller (if graph.publish_multiarray, off by default)",
        capture=" --set graph.publish_multiarray=true",
        sub="plant with command_interface:=multiarray",
        rate="1 kHz", qos=QOS_STREAM, units="N*m",
        fields=[("layout", "empty (a flat vector), as ros2_control's forward command controllers take it"),
                ("data", "joint torques in /joint_states order; unstamped, so the plant takes it as answering its newest state")]),
    "/controller/state": dict(
        type="sensor_msgs/msg/JointState", pub="controller", sub="run_all (progress and summary), recorder, plots",
        rate="1 kHz (every graph.controller_state_every ticks)", qos=QOS_STREAM,
        units="m, m/s, N, m; see names",
        fields=[("header.stamp", "the state's stamp this tick used"),
                ("name", "labels of the entries: e_x, e_y (x - x_d, m), s_x, s_y (sliding variable, m/s), F_hat_x, F_hat_y (fuzzy estimate, N), tau_a_x, tau_a_y (object-space command, N), x_d, y_d (m), then e_FI_arm<i>_f<x|y> (measured internal-force error F_I - F_Id of the wrench sample used, N), then tau_arm<i>_joint<j> (the command sent, N*m), then load_hat_x, load_hat_y (the load observer's estimate, N; 0 when it is off)"),
                ("position", "the values (a stamped named vector; velocity and effort are empty)")]),
    "/reference/trajectory": dict(
        type="trajectory_msgs/msg/JointTrajectory", pub="reference", sub="controller",
        rate="a window of new knots every graph.reference_period (0.02 s), keeping graph.reference_horizon (0.2 s) ahead; the first window holds the whole horizon",
        qos=QOS_LATCHED, units="m, m/s, m/s^2; frame `world`",
        fields=[("header.stamp", "plant time 0 (the epoch); time_from_start is then the plant time of each knot"),
                ("joint_names", "`object_x`, `object_y`"),
                ("points[].positions / velocities / accelerations", "x_d, xdot_d, xddot_d at the knot"),
                ("points[].time_from_start", "knot times on the control grid (one per control period); the controller samples the knot at exactly the state's stamp (quintic Hermite between knots)")]),
    "/reference/internal_force": dict(
        type="trajectory_msgs/msg/JointTrajectory", pub="reference", sub="controller",
        rate="with every trajectory window", qos=QOS_LATCHED, units="N, world frame",
        fields=[("joint_names", "`arm<i>_fx`, `arm<i>_fy`"),
                ("points[].effort", "desired internal force F_Id (sum over arms is zero), valid from time_from_start until the next point"),
                ("points[].time_from_start", "plant time from the epoch in header.stamp")]),
    "/diagnostics": dict(
        type="diagnostic_msgs/msg/DiagnosticArray", pub="plant, controller, reference", sub="run_all, recorder, rqt_robot_monitor",
        rate="1 Hz per node (plus a final one at the end of a lockstep run)", qos="reliable, volatile, keep last 10",
        units="see keys",
        fields=[("status[].name", "`dualarm/plant`, `dualarm/controller` or `dualarm/reference`"),
                ("status[].level", "OK; plant WARN in safe hold; controller WARN without reference or wrench, ERROR on stale state (it then stops commanding)"),
                ("status[].values (plant)", "sim_time_s, steps, engine (plant.engine), constraint_violation_max_m (the grasps' largest violation so far, m: 0 on the analytic engine), object_x_m/y_m, mode (command or hold), watchdog_engagements, hold_steps, hold_moved_mm (object motion since the last hold began), hold_started_s, hold_after_last_command_ms, commands accepted / rejected / late, rejected counts per reason, latency_ms p50/p99/max (state publish to command receipt), step_cost_ms, tick_late_ms (tick start minus deadline), published_ms (last publish done minus deadline), `sent: <topic>` per published topic"),
                ("status[].values (controller)", "rate_hz, period_error_ms p50/p99/max, compute_ms, state_age_ms, state_arrival_ms (receipt minus stamp), ticks, commands, overruns, missed_ticks, state_late, late_states_answered (late states answered in a paced catch-up), stale_wrench, tracking_error_m and internal_force_error_max_N (the newest tick), input rejected per reason, `sent: <topic>`; loop statistics cover the last 1000 ticks"),
                ("status[].values (reference)", "windows, next_knot, horizon_s, `sent: <topic>`")]),
    "/viz/markers": dict(
        type="visualization_msgs/msg/MarkerArray", pub="viz", sub="RViz, Foxglove (3D panel), recorder",
        rate="30 Hz of plant time (viz rate_hz) on either clock: a state is drawn when its stamp reaches the next multiple of 1/rate_hz",
        qos="reliable, volatile, keep last 10", units="m; frame `world` (there is no /tf: tf2_msgs is not on the package index, so every marker is in `world`); force arrows 0.02 m per N",
        fields=[("markers[].header.stamp", "the stamp of the /joint_states message drawn"),
                ("markers[].ns, id", "`bases`, `links` (one LINE_STRIP per arm, id = arm - 1), `joints`, `object` (a CUBE spanning the grasp points), `grasps`, `force` (ARROW per arm: F_e_i at its grasp point), `F_Id` (fainter ARROW per arm), `reference path` (x_d over the last 6.3 s and the window ahead), `x_d`; ids are stable, so a display updates in place"),
                ("markers[].points / pose", "forward kinematics of the joint states (eq. 8) with the scenario's geometry: agrees with /object/state to rounding")]),
    "/clock": dict(
        type="rosgraph_msgs/msg/Clock", pub="plant (sim clock only)", sub="every node with use_sim_time",
        rate="one per plant step, as fast as lockstep runs", qos="reliable, volatile, keep all (the recorder gets every step's clock; use_sim_time subscribers take the newest)",
        units="s", fields=[("clock", "plant time; advances by one control period per step")]),
}
