"""A launcher's child asked to stop while it is still importing (run_all's run ended before
its viz had started: ``--duration 0.001``) stops as it does once running: exit 0, no
KeyboardInterrupt traceback from inside an import."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest


@pytest.mark.parametrize("command", [["dualarm_ros.nodes.viz"], ["dualarm_ros.nodes.plant"],
                                     ["dualarm_ros.record", "BAG"]], ids=["viz", "plant", "record"])
def test_a_child_stopped_during_its_imports_exits_cleanly(command, ros_env, tmp_path):
    r, w = os.pipe()   # the lifeline, as run_all hands it to each child
    env = dict(ros_env, DUALARM_LIFELINE_FD=str(r), DUALARM_LAUNCHER_PID=str(os.getpid()))
    args = [str(tmp_path / "bag") if a == "BAG" else a for a in command]
    try:
        p = subprocess.Popen([sys.executable, "-m", *args], env=env, pass_fds=(r,), stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
        time.sleep(0.2)   # inside its imports (rclpy's alone take longer); a later SIGINT is the usual stop
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        os.close(r)
        os.close(w)
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err[-3000:]
    assert p.returncode == 0, err[-3000:]
