"""``bag play``: a bag played while the recorder records it comes back byte for byte.

The ROS test records a 2 s sim-clock run (``run_all --record``), plays it with
``python -m dualarm_ros.bag.play`` while ``python -m dualarm_ros.record`` records the
replay on the same ``ROS_DOMAIN_ID``, and compares the CDR bytes of every topic's
messages, in order. No timing is asserted (``benchmarks/play_timing.py`` measures
it). The other tests check that bad input gets one line naming it, before any node starts.
"""

import signal
import subprocess
import sys

import pytest
from graph_wait import Launched

from dualarm_sim.recordings import raw_messages

PY = sys.executable
PLAY = [PY, "-m", "dualarm_ros.bag.play"]
#: Nodes whose own parameter declarations reach /parameter_events during the replay.
OWN_NODES = {"/recorder", "/rosbag2_player"}


def per_topic(bag) -> dict[str, list[bytes]]:
    """Topic -> the CDR bytes of its messages, in the bag's order."""
    out: dict[str, list[bytes]] = {}
    for topic, _type, _log, _pub, _seq, data in raw_messages(bag):
        out.setdefault(topic, []).append(bytes(data))
    return out


def node_of(event: bytes) -> str:
    """The ``node`` field of a serialized rcl_interfaces/ParameterEvent."""
    from rcl_interfaces.msg import ParameterEvent
    from rclpy.serialization import deserialize_message

    return deserialize_message(event, ParameterEvent).node


@pytest.mark.ros
@pytest.mark.slow
def test_a_played_bag_recorded_again_holds_the_same_bytes(ros_env, tmp_path):
    original, replayed = tmp_path / "bag", tmp_path / "replayed"
    run = subprocess.run([PY, "-m", "dualarm_ros.run_all", "--clock", "sim", "--duration", "2",
                          "--record", str(original), "--output", str(tmp_path / "run")],
                         env=ros_env, capture_output=True, text=True, timeout=400)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]

    recorder = Launched(["-m", "dualarm_ros.record", str(replayed)], ros_env)
    try:
        # The player waits until every topic has a subscriber (the recorder subscribes to
        # all of them at start-up), and at the end until the recorder acknowledged all.
        play = subprocess.run([*PLAY, str(original), "--wait-for-subscribers", "300", "--progress-rate", "0"],
                              env=ros_env, capture_output=True, text=True, timeout=600)
        assert play.returncode == 0, play.stdout[-3000:] + play.stderr[-3000:]
        assert "no subscriber" not in play.stdout and "acknowledged" not in play.stdout, play.stdout
        recorder.proc.send_signal(signal.SIGINT)
        out = recorder.finish(120)
    finally:
        recorder.kill()
    assert recorder.returncode == 0, out[-3000:]

    before, after = per_topic(original), per_topic(replayed)
    assert sorted(after) == sorted(before)
    assert sum(map(len, before.values())) > 10_000  # 2 s of 1 kHz streams, not an empty run
    # the recorder and the player announce their own parameters on /parameter_events
    after["/parameter_events"] = [m for m in after.get("/parameter_events", []) if node_of(m) not in OWN_NODES]
    for topic, messages in before.items():
        assert len(after[topic]) == len(messages), f"{topic}: {len(after[topic])} of {len(messages)} messages"
        assert after[topic] == messages, f"{topic}: the same count, but bytes or order differ"
    summary = play.stdout.strip().splitlines()[-1]
    assert summary.startswith(f"play: {sum(map(len, before.values()))} messages in "), summary


@pytest.mark.parametrize("extra, says", [
    (["--rate", "0"], "--rate '0' is out of range: must be a number > 0"),
    (["--start-offset", "-1"], "--start-offset '-1' is out of range: must be a number >= 0"),
    (["--clock", "nan"], "--clock 'nan' is out of range: must be a number > 0"),
    (["--remap", "/a=/b"], "--remap '/a=/b' is not OLD:=NEW"),
])
def test_bad_options_get_one_line_naming_them(tmp_path, extra, says):
    out = subprocess.run([*PLAY, str(tmp_path), *extra], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and says in out.stderr.splitlines()[-1], out.stderr


def test_a_bag_without_a_summary_points_to_repair(tmp_path):
    (tmp_path / "b_0.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 64)  # the magic, then nothing whole
    out = subprocess.run([*PLAY, str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stderr
    assert out.stderr.startswith("play: ") and "--repair" in out.stderr and len(out.stderr.splitlines()) == 1, out.stderr


def test_a_missing_bag_is_named(tmp_path):
    out = subprocess.run([*PLAY, str(tmp_path / "nope")], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and out.stderr == f"play: {tmp_path / 'nope'}: no such path\n"


def test_the_keys_pause_step_and_change_the_rate_without_a_jump():
    """rosbag2's keys on the player's schedule: no bag time lost or skipped at a change."""
    from types import SimpleNamespace

    from dualarm_ros.bag.play import DOWN, RIGHT, UP, Player, Schedule

    sched = Schedule(1.0, bag_ns=1_000_000_000, wall_ns=0)
    player = SimpleNamespace(schedule=sched, step=False, show_progress=lambda now: None)
    keys = lambda text, now: Player.on_keys(player, text, now)  # noqa: E731
    keys(UP + UP, 500_000_000)                         # 0.5 s played at rate 1, then 1.21
    assert sched.rate == pytest.approx(1.21) and sched.bag_now(500_000_000) == 1_500_000_000
    assert sched.bag_now(1_500_000_000) == 1_500_000_000 + 1_210_000_000
    assert abs(sched.due(2_710_000_000) - 1_500_000_000) <= 1   # the schedule of what is still to come scales
    keys(DOWN, 1_500_000_000)
    assert sched.rate == pytest.approx(1.1) and sched.bag_now(1_500_000_000) == 2_710_000_000
    keys(RIGHT, 1_600_000_000)                         # not paused: the Right arrow does nothing
    assert not player.step
    keys(" " + RIGHT, 1_600_000_000)                   # pause, then one message
    assert sched.paused and player.step and sched.bag_now(9_000_000_000) == 2_820_000_000
    keys("-" * 1000, 1_700_000_000)                    # the rate stays in its range
    assert sched.rate == pytest.approx(0.01)
    keys(" ", 2_000_000_000)                           # resumed where it paused
    assert not sched.paused and sched.bag_now(3_000_000_000) == 2_820_000_000 + 10_000_000
