"""A process stops when asked, and by itself when its launcher is gone.

Two things end a node's process: a signal (SIGINT, SIGTERM) and the death of the launcher
that started it (``run_all``, by whatever signal, SIGKILL included).

*Signals* only set a flag (:func:`stop_requested`), which the deadline loop reads every
pass (it never waits longer than 1 ms). A handler that shut the context down itself took
rclpy's context locks from inside a signal handler; a second signal arriving while the
first handler held them deadlocked the process, which then outlived its launcher (seen
with the launcher SIGKILLed: controller and reference left running, one at 40 % of a
core). A second signal ends the process at once.

*The launcher* keeps the write end of a pipe, the *lifeline*, and gives each child the
read end (``DUALARM_LIFELINE_FD``) and its pid (``DUALARM_LAUNCHER_PID``). The kernel
closes the write end when the launcher dies, however it dies, so the read end reports
end-of-file: the child logs it and stops. ``PR_SET_PDEATHSIG`` (set by the child itself,
then the parent's pid checked, which closes the race with a launcher that died first) is
the second line. Its signal is SIGUSR2, not SIGTERM: the kernel sends it once for each of
the launcher's threads the child is handed to as they die (measured: two or three
SIGTERMs per child), and a second SIGTERM ends a process at once. Either way a stopping
process that has not exited within :data:`GRACE_S` (a middleware teardown that hangs)
is ended by the kernel.

One daemon thread blocks in ``read`` on the lifeline: no polling, no wake-ups, nothing
for the 1 kHz loop to share its CPU with.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading

#: Environment variables the launcher sets for its children.
LIFELINE_ENV = "DUALARM_LIFELINE_FD"
LAUNCHER_ENV = "DUALARM_LAUNCHER_PID"

#: How long a process that was asked to stop may take to exit before the kernel ends it
#: (``alarm(2)``: SIGALRM's default action needs no Python thread, so it also ends a
#: teardown spinning in C with the GIL held, as rclpy's ``destroy_node`` was seen to).
GRACE_S = 8

_state = {"stop": False, "signals": 0, "why": None, "said": False}


def stop_requested() -> bool:
    """Whether a signal or the launcher's death has asked this process to stop."""
    return _state["stop"]


def request_stop(why: str) -> None:
    """Ask the process to stop, and give it :data:`GRACE_S` to do so.

    Lock-free: safe in a signal handler and from any thread.
    """
    if not _state["stop"]:
        _state["why"] = why
        _state["stop"] = True
        arm_grace()


def arm_grace() -> None:
    """End the process (SIGALRM, default action) :data:`GRACE_S` from now unless it has
    exited; a teardown calls it too, so a hang there cannot keep the process alive."""
    signal.alarm(GRACE_S)  # SIGALRM's disposition is the default (install() sees to it)


def _on_signal(signum, _frame) -> None:
    _state["signals"] += 1
    if _state["signals"] > 1:
        # Asked twice (run_all's SIGTERM after a SIGINT that did not stop it): no second
        # clean-up; the process ends by the signal itself, as with no handler.
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)
        return
    request_stop(signal.Signals(signum).name)


def install(name: str, on_stop=None, signals: bool = True) -> None:
    """SIGINT/SIGTERM set the stop flag; the launcher's death does too.

    ``on_stop`` (if given) is called from the watcher thread when the launcher is gone (a
    recorder sets its own stop flag with it); ``signals=False`` leaves the signal
    handlers to the caller. Call once, early in ``main``, from the main thread.
    """
    signal.signal(signal.SIGALRM, signal.SIG_DFL)
    if signals:
        signal.signal(signal.SIGINT, _on_signal)
        signal.signal(signal.SIGTERM, _on_signal)
    fd = _lifeline_fd()
    if _LIBC is not None and os.environ.get(LAUNCHER_ENV):
        signal.signal(PDEATH_SIGNAL, lambda *_: _launcher_died(name, None))
        _LIBC.prctl(_PR_SET_PDEATHSIG, PDEATH_SIGNAL)
        if str(os.getppid()) != os.environ[LAUNCHER_ENV]:
            _launcher_died(name, None)
    if fd is not None:
        threading.Thread(target=_watch, args=(name, fd, on_stop), name="dualarm-lifeline",
                         daemon=True).start()


def install_stopping(name: str, state: dict, key: str) -> None:
    """SIGINT, SIGTERM and the launcher's death set ``state["signal"]`` and, once
    ``state[key]`` holds the tool's loop object, its ``stop`` flag (the player, the
    Foxglove bridge: loops that end themselves rather than through rclpy's handlers)."""
    def on_signal(signum, _frame):
        state["signal"] = signum
        if key in state:
            state[key].stop = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    install(name, on_stop=lambda: on_signal(signal.SIGTERM, None), signals=False)


def _lifeline_fd() -> int | None:
    raw = os.environ.get(LIFELINE_ENV)
    if not raw:
        return None
    try:
        fd = int(raw)
        os.fstat(fd)
    except (ValueError, OSError):
        return None
    return fd


def _launcher_died(name: str, on_stop) -> None:
    request_stop("launcher gone")
    _state["why"] = "launcher gone"
    if on_stop is not None:
        on_stop()


def _watch(name: str, fd: int, on_stop) -> None:
    while os.read(fd, 1) != b"":  # nothing is ever written: this returns at end-of-file
        pass
    _launcher_died(name, on_stop)
    say_if_orphaned(name)


def say_if_orphaned(name: str) -> None:
    """Log (once) that the launcher is gone, if it is: from the watcher, or from ``main``
    on its way out when the parent-death signal's stop won the race."""
    if _state["why"] == "launcher gone" and not _state["said"]:
        _state["said"] = True
        print(f"[{name}] the launcher (pid {os.environ.get(LAUNCHER_ENV, '?')}) is gone; stopping",
              file=sys.stderr, flush=True)


def lifeline_for_children() -> tuple[int, dict]:
    """For a launcher: the read end to pass to children (``pass_fds``) and their environment
    entries. The write end stays open in this process, unused, until it exits."""
    r, w = os.pipe()
    os.set_inheritable(r, True)
    _keep.append(w)
    return r, {LIFELINE_ENV: str(r), LAUNCHER_ENV: str(os.getpid())}


_keep: list[int] = []

#: The parent-death signal. Not SIGTERM: the kernel sends it again each time the child is
#: handed to another of the dying launcher's threads, and a second SIGTERM means "now".
PDEATH_SIGNAL = signal.SIGUSR2
_PR_SET_PDEATHSIG = 1

try:
    _LIBC = ctypes.CDLL("libc.so.6", use_errno=True)
except OSError:
    _LIBC = None
