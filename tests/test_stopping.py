"""The one stop convention (runtime/lifeline.py) and the one ``--ros-args`` split
(runtime/arguments.py): what a signal does to a tool, a recorder-like loop and a node.

Each case runs in a process of its own: the stop flag is process-wide and never cleared.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap

import pytest

from dualarm_ros.runtime.arguments import malformed_param_args, split_ros_args


def _run(body: str) -> subprocess.CompletedProcess:
    code = "import os, signal\nfrom dualarm_ros.runtime import lifeline\n" + textwrap.dedent(body)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)


def test_a_patient_process_takes_every_signal_as_one_request_and_its_loop_hears_it():
    out = _run("""
        class Loop:
            stop = False
        early, late = Loop(), Loop()
        lifeline.route_signals(patient=True)
        lifeline.stops(early)
        os.kill(os.getpid(), signal.SIGINT)
        os.kill(os.getpid(), signal.SIGTERM)  # a second signal: the same request, no exit
        lifeline.stops(late)                  # handed over after the request: stopped at once
        print(early.stop, late.stop, lifeline.stop_requested(), lifeline.STOP.is_set(),
              signal.Signals(lifeline.stop_signal()).name)
        """)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["True", "True", "True", "True", "SIGINT"]


def test_a_nodes_second_signal_ends_it_at_once():
    out = _run("""
        lifeline.route_signals(patient=False)
        os.kill(os.getpid(), signal.SIGINT)
        print("asked", lifeline.stop_requested(), flush=True)
        signal.alarm(0)  # the grace period armed by the first request: not what ends it here
        os.kill(os.getpid(), signal.SIGINT)
        print("not reached", flush=True)
        """)
    assert out.returncode == -signal.SIGINT, (out.returncode, out.stderr)
    assert out.stdout.split() == ["asked", "True"]


def test_no_signal_no_stop():
    out = _run("""
        lifeline.route_signals()
        print(lifeline.stop_requested(), lifeline.stop_signal())
        """)
    assert out.stdout.split() == ["False", "None"], out.stderr


@pytest.mark.parametrize("argv, ours, ros", [
    (["echo", "/t"], ["echo", "/t"], []),
    (["echo", "/t", "--ros-args", "-r", "__ns:=/a"], ["echo", "/t"], ["--ros-args", "-r", "__ns:=/a"]),
    (["a", "--ros-args", "-p", "x:=1", "--", "-v", "--ros-args", "-p", "y:=2"],
     ["a", "-v"], ["--ros-args", "-p", "x:=1", "--ros-args", "-p", "y:=2"]),
])
def test_ros_args_are_split_off_as_rcl_reads_them(argv, ours, ros):
    assert split_ros_args(argv) == (ours, ros)


def test_a_param_without_value_is_named_in_one_line():
    assert malformed_param_args(["--ros-args", "-p", "controller.K_I:=0.5"]) is None
    assert malformed_param_args(["--ros-args", "-p", "controller.K_I"]) == (
        "-p 'controller.K_I' has no ':=': allowed -p NAME:=VALUE, e.g. -p controller.K_I:=0.5")
    assert "without NAME:=VALUE" in malformed_param_args(["--ros-args", "-p"])
