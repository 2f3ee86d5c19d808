"""The loop's plumbing that needs no graph: idle work and the machine-floor loop."""

import time

import pytest

from dualarm_ros.runtime.idle import IdleWork
from dualarm_ros.runtime.loop import DeadlineLoop
from dualarm_ros.perf.loop_floor import merge_stalls, run, stall_figures


def test_idle_work_runs_jobs_in_order_one_step_at_a_time():
    idle = IdleWork()
    idle.attached = True  # spun by spin_with_deadlines: nothing runs until a step
    log = []

    def steps():
        log.append("a1")
        yield
        log.append("a2")
        idle.run_all()  # asked again from inside a step: no re-entry
        yield
        log.append("a3")

    idle.add(steps, "diag")
    idle.add(steps, "diag")  # the same key still queued: not added twice
    idle.add(lambda: log.append("b"))
    assert log == []
    idle.step()                        # turns the job into its generator
    idle.step()
    assert log == ["a1"]
    while idle.jobs:
        idle.step()
    assert log == ["a1", "a2", "a3", "b"]
    assert not idle.keys
    idle.add(steps, "diag")            # the key is free again
    assert len(idle.jobs) == 1


def test_idle_work_drops_a_job_that_raises_and_runs_at_once_when_not_attached():
    idle = IdleWork()
    idle.attached = True
    idle.add(lambda: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        idle.step()
    assert not idle.jobs
    free = IdleWork()                  # a node spun by someone else's executor
    done = []
    free.add(lambda: done.append(1))
    assert done == [1] and not free.jobs


def test_stall_figures_count_the_deadlines_a_stall_costs():
    period = 1_000_000
    stalls = [(0, 1_500_000), (5, 4_200_000)]  # (wall ns, lateness ns)
    f = stall_figures(stalls, period, 1000)
    assert f["stalls"] == 2 and f["deadlines_lost_to_stalls"] == 1 + 4
    assert f["stalled_ms"] == pytest.approx(5.7) and f["longest_stall_ms"] == pytest.approx(4.2)
    assert f["stall_free_ratio"] == pytest.approx(1 - 5 / 1000)
    assert stall_figures([], period, 1000)["stall_free_ratio"] == 1.0


def test_floor_loop_reports_consistent_figures():
    out = run(0.2, spin=False)
    assert out["deadlines"] == 200
    assert 0.0 < out["kept_ratio"] <= 1.0
    pe = out["period_error_ms"]
    assert 0.0 <= pe["p50"] <= pe["p99"] <= pe["p999"] <= pe["max"]
    assert out["stalls"] == len(out["stall_list"])


def test_stalls_seen_on_two_cpus_at_once_count_once():
    # (wall ns at wake-up, lateness ns): [5, 10] on one CPU overlaps [8, 12] on the other
    merged = merge_stalls([(10, 5), (30, 3)], [(12, 4), (40, 2)])
    assert merged == [(12, 7), (30, 3), (40, 2)]


@pytest.mark.wall
def test_publish_bench_runs_and_reports(ros_env):
    """The publish-cost benchmark runs end to end (figures only; no timing is asserted)."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "benchmarks.bench_publish", "--duration", "1"], env=ros_env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "publish at 1 kHz, depth 300 (subscriber 300), 1000 publishes" in out.stdout, out.stdout


def test_log_later_logs_each_level_from_the_idle_queue(ros_env, monkeypatch):
    """Several severities through one helper: rclpy refuses one call site with two."""
    import rclpy

    from dualarm_ros.runtime.idle import log_later

    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):  # this process's node, too
        monkeypatch.setenv(key, ros_env[key])
    rclpy.init()
    try:
        node = rclpy.create_node("log_later_probe")
        node.idle = IdleWork()
        node.idle.attached = True
        for level in ("error", "info", "warn", "error", "info"):
            log_later(node, level, f"log_later test: {level}")
        assert len(node.idle.jobs) == 5
        node.idle.run_all()  # raised ValueError when one lambda logged at every level
        assert not node.idle.jobs
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_a_loop_behind_its_deadlines_still_gives_the_executor_its_turn(ros_env, monkeypatch):
    """A loop that never catches up (each tick takes longer than its period) still serves the
    node's timers (its diagnostics) about every 0.1 s; before, such a loop fired tick after
    tick and the executor, and with it the node's /diagnostics, fell silent."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from dualarm_ros.runtime.loop import spin_with_deadlines

    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, ros_env[key])
    rclpy.init()
    try:
        node = rclpy.create_node("behind_probe")
        fired, ticks = [], []
        node.create_timer(0.05, lambda: fired.append(time.monotonic()))

        def tick(k, now):
            ticks.append(k)
            time.sleep(0.0012)  # longer than the 1 ms period: the loop stays behind

        node.loop = DeadlineLoop(time.time_ns(), 1_000_000, 0, tick, catch_up=True, first_tick=0)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        end = time.monotonic() + 1.5
        spin_with_deadlines(rclpy, executor, [node], keep_going=lambda: time.monotonic() < end, shutdown=False)
        behind_ms = (time.time_ns() - node.loop.epoch_ns) / 1e6 - node.loop.k
        assert behind_ms > 100, f"the loop was meant to fall behind: {behind_ms:.0f} ms"
        assert len(fired) >= 5, f"timer fired {len(fired)} times in 1.5 s while the loop was behind ({len(ticks)} ticks)"
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_deadline_loop_can_be_held_back_past_a_deadline():
    """not_before() holds a tick past its deadline (the plant's paced catch-up), only when
    it is later than the deadline, and says so in ``held``."""
    hold = [0]
    loop = DeadlineLoop(1_000, 100, 0, lambda k, now: None, catch_up=True, first_tick=3,
                        not_before=lambda: hold[0])
    assert loop.next_deadline_ns() == 1_300 and not loop.held
    hold[0] = 1_250  # earlier than the deadline: no effect
    assert loop.next_deadline_ns() == 1_300 and not loop.held
    hold[0] = 1_360
    assert loop.next_deadline_ns() == 1_360 and loop.held
    hold[0] = 0
    assert loop.next_deadline_ns() == 1_300 and not loop.held


def test_idle_poll_request_is_written_and_held_until_released(tmp_path):
    """The PM QoS request is one native int32 (the kernel's format), kept open: the request
    lasts while the descriptor does, and release() ends it."""
    import os
    import struct

    from dualarm_ros.runtime.pm_qos import hold_idle_poll, release

    dev = tmp_path / "cpu_dma_latency"
    dev.write_bytes(b"\xff" * 4)
    fd = hold_idle_poll(str(dev))
    assert fd is not None
    os.fstat(fd)  # still open: the request holds
    assert dev.read_bytes() == struct.pack("i", 0)
    release(fd)
    with pytest.raises(OSError):
        os.fstat(fd)
    fd = hold_idle_poll(str(dev), latency_us=25)
    assert struct.unpack("i", dev.read_bytes())[0] == 25
    release(fd)
    release(None)  # nothing held: a no-op


def test_idle_poll_is_silently_not_done_where_not_permitted(tmp_path):
    from dualarm_ros.runtime.pm_qos import hold_idle_poll

    assert hold_idle_poll(str(tmp_path / "missing" / "cpu_dma_latency")) is None
    assert hold_idle_poll(str(tmp_path)) is None  # a directory: not writable as a device
    with pytest.raises(ValueError, match=r"latency_us = -1 .* >= 0"):
        hold_idle_poll(str(tmp_path / "x"), latency_us=-1)


def test_a_child_that_ignores_sigint_and_sigterm_shows_its_stacks_and_is_killed():
    """run_all's stop: SIGINT, then (with the child's stacks asked for) SIGTERM, then SIGKILL."""
    import subprocess
    import sys

    from dualarm_ros.run_all import stop_children

    stubborn = ("import signal, time\n"
                "from dualarm_ros.runtime.process import dump_stacks_on_sigusr1\n"
                "dump_stacks_on_sigusr1()\n"
                "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
                "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
                "def stuck_here():\n"
                "    while True:\n"
                "        time.sleep(0.01)\n"
                "print('ready', flush=True)\n"
                "stuck_here()\n")
    polite = "import time\ntry:\n    time.sleep(60)\nexcept KeyboardInterrupt:\n    pass\n"
    kids = {"stubborn": subprocess.Popen([sys.executable, "-c", stubborn], stdout=subprocess.PIPE,
                                         stderr=subprocess.PIPE, text=True),
            "polite": subprocess.Popen([sys.executable, "-c", polite])}
    assert kids["stubborn"].stdout.readline().strip() == "ready"
    assert stop_children(kids, timeout=1.0) == ["stubborn"]
    assert kids["polite"].returncode == 0
    assert kids["stubborn"].returncode == -9
    assert "in stuck_here" in kids["stubborn"].stderr.read()


def test_paced_catch_up_holds_a_tick_at_most_half_a_period_unless_a_period_behind_and_always_gains():
    """PlantNode.catch_up_hold on a stand-in for the node: state k went out at ``wall``
    and its command has not come; the next tick (k + 1) is due at epoch + (k + 1) dt."""
    from types import SimpleNamespace

    from dualarm_ros.nodes.plant import PlantNode

    ms = 1_000_000
    epoch, k = 5_000 * ms, 40
    due_next = epoch + (k + 1) * ms

    def hold(wall, cmd_k=k - 1, holding=False, work=100_000):
        node = SimpleNamespace(holding=holding, cmd=(cmd_k, ()), k=k, published_wall=[(k, wall)],
                               tick_started_ns=wall - work, catch_up_wait_ns=600_000, epoch_ns=epoch, dt_ns=ms)
        return PlantNode.catch_up_hold(node)

    # On time (state out 0.3 ms into the period): the wait ends before the next deadline,
    # so nothing is held back.
    assert hold(due_next - 700_000) == due_next - 100_000
    # Behind by less than a period: at most half a period past the deadline.
    assert hold(due_next + 200_000) == due_next + 500_000
    assert hold(due_next - 50_000) == due_next + 500_000
    # A period or more behind (after a stall): the full wait, paced catch-up.
    assert hold(due_next + 5 * ms) == due_next + 5 * ms + 600_000
    # ... but a tick whose own work took 0.5 ms waits only to 0.8 of a period after it
    # began, so the catch-up still gains; one whose work took a period does not wait.
    assert hold(due_next + 5 * ms, work=500_000) == due_next + 5 * ms + 300_000
    assert hold(due_next + 5 * ms, work=ms) < due_next + 5 * ms
    # Answered already, or in the safe hold: no wait.
    assert hold(due_next + 5 * ms, cmd_k=k) == 0
    assert hold(due_next + 5 * ms, holding=True) == 0


def test_a_child_killed_at_teardown_is_a_warning_and_an_error_exit_fails_the_run():
    import signal

    from dualarm_ros.run_all import teardown_verdict

    ok = {"plant": 0, "controller": -signal.SIGINT, "reference": -signal.SIGTERM, "record": None}
    assert teardown_verdict(ok, []) == (0, [])
    code, lines = teardown_verdict({**ok, "plant": -signal.SIGKILL}, ["plant"])
    assert code == 0 and lines and "WARNING: child 'plant' hung while shutting down" in lines[0]
    code, lines = teardown_verdict({**ok, "controller": 3}, [])
    assert code == 1 and lines == ["run_all: child 'controller' exited with code 3"]
    # Killed by someone else (not by run_all's stop): still an error.
    code, _ = teardown_verdict({**ok, "reference": -signal.SIGKILL}, [])
    assert code == 1
