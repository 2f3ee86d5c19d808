"""benchmarks.late_ticks: each cause of a late tick, recognised in a synthetic ftrace text.

The lines are in the kernel's format (``comm-pid [cpu] flags ts: event: fields``), as
``/sys/kernel/tracing/trace`` prints them. The plant thread is pid 100, on CPU 1; its tick
is due at t = 10.000 s (trace clock) and started at ``START``.
"""

import numpy as np
import pytest

from benchmarks.late_ticks import PlantLog, analyse, episodes, explain

PLANT = 100
DUE = 10.000


def line(comm, pid, cpu, ts, event, fields):
    return f"{comm:>16}-{pid:<7} [{cpu:03d}] d..2. {ts:.6f}: {event}: {fields}"


def switch(cpu, ts, prev, next_, state="S"):
    (pc, pp, ppr), (nc, np_, npr) = prev, next_
    return line(pc, pp, cpu, ts, "sched_switch",
                f"prev_comm={pc} prev_pid={pp} prev_prio={ppr} prev_state={state} ==> "
                f"next_comm={nc} next_pid={np_} next_prio={npr}")


def wakeup(waker, cpu, ts, target_cpu=1):
    return line(waker[0], waker[1], cpu, ts, "sched_wakeup",
                f"comm=python pid={PLANT} prio=58 target_cpu={target_cpu:03d}")


def timer_start(ts, ptr, expires_ns):
    return line("python", PLANT, 1, ts, "hrtimer_start",
                f"hrtimer={ptr} function=hrtimer_wakeup expires={expires_ns} softexpires={expires_ns} mode=ABS")


def timer_expire(who, ts, ptr, now_ns):
    return line(who[0], who[1], 1, ts, "hrtimer_expire_entry", f"hrtimer={ptr} function=hrtimer_wakeup now={now_ns}")


def tick(ts):
    return line("<idle>", 0, 1, ts, "hrtimer_expire_entry",
                f"hrtimer=00000000aa function=tick_nohz_handler now={int(ts * 1e9)}")


P = ("python", PLANT, 58)
IDLE = ("swapper/1", 0, 120)
DDS = ("dds.ev.0", 200, 59)
HOG = ("drop-caches", 314, 120)


def run(lines, start):
    log = PlantLog(PLANT)
    for ln in lines:
        log.feed(ln)
    return explain(log, DUE, start)


def sleep_on_a_timer(cpu_holder, fires_at, runs_at):
    """The plant sleeps at 9.99902 on a timer due at 9.99985 (the wake-early margin); the
    interrupt comes at ``fires_at`` with ``cpu_holder`` on its CPU, and it runs at ``runs_at``."""
    return [switch(1, 9.9990, IDLE, P, "R"), timer_start(9.99901, "ff01", 9_999_850_000),
            switch(1, 9.99902, P, cpu_holder),
            timer_expire(cpu_holder, fires_at, "ff01", int(round(fires_at * 1e9))), wakeup(cpu_holder, 1, fires_at),
            switch(1, runs_at, cpu_holder, P, "R")]


def test_a_timer_that_fires_late_on_an_idle_cpu():
    why = run(sleep_on_a_timer(IDLE, 10.00200, 10.00201), 10.0021)
    assert why["cause"] == "timer late"
    assert why["by_ms"] == pytest.approx(2.15, abs=1e-6)
    assert why["cpu_was"] == "idle"


def test_woken_in_time_but_its_cpu_held_by_another_task():
    why = run(sleep_on_a_timer(HOG, 9.999851, 10.00300), 10.0031)
    assert why["cause"] == "waited for its CPU"
    assert why["by_ms"] == pytest.approx(3.149, abs=1e-6)
    assert why["held_by"].startswith("drop-caches (pid 314")


def test_asleep_without_a_timer_until_another_thread_wakes_it():
    lines = [switch(1, 9.9990, IDLE, P, "R"), switch(1, 9.99950, P, IDLE),
             line("dds.ev.0", 200, 0, 10.00199, "sched_switch",
                  "prev_comm=swapper/0 prev_pid=0 prev_prio=120 prev_state=R ==> "
                  "next_comm=dds.ev.0 next_pid=200 next_prio=59"),
             wakeup(("dds.ev.0", 200), 0, 10.00200), switch(1, 10.00201, IDLE, P, "R")]
    why = run(lines, 10.0021)
    assert why["cause"] == "blocked on another thread"
    assert why["woken_by"] == "dds.ev.0 (pid 200)"


def test_on_its_cpu_while_the_cpu_records_nothing():
    lines = [switch(1, 9.9990, IDLE, P, "R"), tick(9.99905), tick(10.00250)]
    why = run(lines, 10.0026)
    assert why["cause"] == "CPU stalled while running"
    assert why["by_ms"] == pytest.approx(3.45, abs=1e-6)


def test_busy_with_events_all_along_is_its_own_work():
    lines = [switch(1, 9.9990, IDLE, P, "R")]
    lines += [line("python", PLANT, 1, 9.9991 + 1e-4 * i, "sched_wakeup",
                   "comm=dds.shm.1 pid=300 prio=59 target_cpu=000") for i in range(22)]
    why = run(lines, 10.0012)
    assert why["cause"] == "own work"


def test_late_ticks_group_into_episodes_and_each_is_explained():
    late = np.zeros(40, dtype=np.int64)
    late[[10, 11, 12, 30]] = [2_000_000, 1_500_000, 1_100_000, 1_200_000]
    late[20] = 900_000  # under the 1 ms threshold: not late
    assert episodes(late) == [[10, 11, 12], [30]]
    # Tick 10 is due at 10.000 s on the trace clock: epoch 9.990 s, realtime = mono.
    lines = sleep_on_a_timer(IDLE, 10.00200, 10.00201)
    res = analyse(lines, PLANT, late, epoch_ns=9_990_000_000, realtime_minus_mono_ns=0)
    assert res["late_ticks"] == 4 and res["episodes"] == 2
    first = res["rows"][0]
    assert (first["tick"], first["late_ticks"], first["cause"]) == (10, 3, "timer late")
    assert res["late_ticks_by_cause"]["timer late"] == 3
    # A timer late on an idle CPU: that CPU was not running. So was it for tick 30: the
    # plant is on CPU 1 from 10.002 s on, and CPU 1 records nothing more.
    assert res["rows"][1]["cause"] == "CPU stalled while running"
    assert first["cpu_did_not_run"] and res["cpu_did_not_run"] == {"episodes": 2, "late_ticks": 4}


def test_the_tick_that_lost_the_most_is_the_one_explained():
    # Tick 10 starts 1.2 ms late; tick 11 should follow at once (catching up) but waits
    # 29.5 ms behind a task that holds the CPU: that is the episode's cause.
    late = np.zeros(20, dtype=np.int64)
    late[10], late[11] = 1_200_000, 30_000_000
    lines = [switch(1, 10.0012, IDLE, P, "R"), switch(1, 10.0014, P, HOG, "R"),
             switch(1, 10.0309, HOG, P, "R")]
    res = analyse(lines, PLANT, late, epoch_ns=9_990_000_000, realtime_minus_mono_ns=0)
    row = res["rows"][0]
    assert (row["tick"], row["explained_tick"]) == (10, 11)
    assert row["lost_ms"] == pytest.approx(29.8, abs=1e-6)
    assert row["cause"] == "waited for its CPU" and row["held_by"].startswith("drop-caches")
    assert row["by_ms"] == pytest.approx(29.5, abs=1e-6)
    # A task held the CPU, which was running: not the host's doing.
    assert not row["cpu_did_not_run"] and res["cpu_did_not_run"] == {"episodes": 0, "late_ticks": 0}
