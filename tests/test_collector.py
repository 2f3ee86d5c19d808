"""The composed graph's collector (run_all's states on the sim clock) keeps every state
published before it stops, also those its executor never got to.

A lockstep run ends with the plant's last step, which the command of the last tick allows;
the controller publishes that tick's /controller/state right after the command, and
run_all's SIGINT could stop the executor before the collector's callback took it: the
run's summary then had 1,499 of 1,500 ticks (the bag of the same run had 1,500).
"""

from __future__ import annotations

import time

import pytest

pytestmark = pytest.mark.ros


def test_stop_keeps_what_the_readers_still_hold(ros_domain_module, tmp_path, monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(ros_domain_module))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.delenv("ROS_STATIC_PEERS", raising=False)
    import rclpy
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState
    from rclpy.duration import Duration
    from rclpy.serialization import deserialize_message

    from dualarm_ros.nodes.collector import collector_node, load_collected
    from dualarm_ros.runtime.topics import observer_qos

    rclpy.init(args=["--ros-args", "--log-level", "error"], domain_id=ros_domain_module)
    try:
        path = tmp_path / "collected.npz"
        collector = collector_node(path)
        talker = rclpy.create_node("talker")
        states = talker.create_publisher(JointState, "controller/state", observer_qos())
        objects = talker.create_publisher(Odometry, "object/state", observer_qos())
        while states.get_subscription_count() < 1 or objects.get_subscription_count() < 1:
            time.sleep(0.01)  # matched within the process; pytest-timeout bounds a hang
        for k in range(5):
            msg = JointState(name=["e1"], position=[float(k)])
            msg.header.stamp.nanosec = k
            states.publish(msg)
            objects.publish(Odometry())
        # Reliable: acknowledged means in the collector's reader history. No executor ever
        # spins the collector, so what it saves is what stop() takes itself.
        assert states.wait_for_all_acked(Duration(seconds=60)) and objects.wait_for_all_acked(Duration(seconds=60))
        collector.stop()
        got = load_collected(path)
        assert len(got["state"]) == 5, f"{len(got['state'])} of 5 /controller/state messages saved"
        assert len(got["object"]) == 5, f"{len(got['object'])} of 5 /object/state messages saved"
        assert [deserialize_message(b, JointState).position[0] for b in got["state"]] == [0.0, 1.0, 2.0, 3.0, 4.0]
        talker.destroy_node()
        collector.destroy_node()
    finally:
        rclpy.try_shutdown()
