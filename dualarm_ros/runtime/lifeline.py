"""A process stops when asked, and by itself when its launcher is gone: the one stop
convention of every process of the project, node, recorder, player, bridge, launcher and
command-line tool.

Two things end a process: a signal (SIGINT, SIGTERM) and the death of the launcher
that started it (``run_all``, by whatever signal, SIGKILL included).

*Signals* only set one flag, :data:`STOP` (:func:`stop_requested`), which the deadline loop
reads every pass (it never waits longer than 1 ms) and every wait of a tool at least every
:data:`POLL_S`; an object handed to :func:`stops` (a recorder's or player's loop) gets
``.stop = True`` with it. A handler that shut the context down itself took
rclpy's context locks from inside a signal handler; a second signal arriving while the
first handler held them deadlocked the process, which then outlived its launcher (seen
with the launcher SIGKILLed: controller and reference left running, one at 40 % of a
core); so the flag takes no lock either. A node's second signal ends it at once; a process
with files to close (``patient``: the recorder's bag, the player, the bridge, the launcher,
a tool) takes every signal as the same request.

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


class _Flag:
    """A flag set once and read often, lock-free: a signal handler may set it at any
    moment, even while the thread it interrupts is setting it (a ``threading.Event`` would
    deadlock there, on its own lock)."""

    __slots__ = ("_set",)

    def __init__(self):
        self._set = False

    def set(self) -> None:
        self._set = True

    def is_set(self) -> bool:
        return self._set


#: Set once a stop was asked (a signal, the launcher's death); nothing clears it.
STOP = _Flag()

#: The longest a tool's wait sleeps before it looks at :data:`STOP` again (s).
POLL_S = 0.1

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_state = {"signal": None, "signals": 0, "why": None, "said": False, "patient": True, "stoppable": []}


def stop_requested() -> bool:
    """Whether a signal or the launcher's death has asked this process to stop."""
    return STOP.is_set()


def stop_signal() -> int | None:
    """The signal that asked this process to stop, if one did."""
    return _state["signal"]


def stops(obj) -> None:
    """Set ``obj.stop = True`` at the stop request (at once if it came already): how a loop
    that ends itself (the recorder's, the player's, the bridge's) hears it."""
    _state["stoppable"].append(obj)
    if STOP.is_set():
        obj.stop = True


def request_stop(why: str, grace: bool = True) -> None:
    """Ask the process to stop and, with ``grace``, give it :data:`GRACE_S` to do so.

    Lock-free: safe in a signal handler and from any thread.
    """
    if not STOP.is_set():
        _state["why"] = why
        STOP.set()
        if grace:
            arm_grace()
    for obj in _state["stoppable"]:
        obj.stop = True


def arm_grace() -> None:
    """End the process (SIGALRM, default action) :data:`GRACE_S` from now unless it has
    exited; a teardown calls it too, so a hang there cannot keep the process alive."""
    signal.alarm(GRACE_S)  # SIGALRM's disposition is the default (install() sees to it)


def _on_signal(signum, _frame) -> None:
    _state["signals"] += 1
    if _state["signals"] > 1 and not _state["patient"]:
        # Asked twice (run_all's SIGTERM after a SIGINT that did not stop it): no second
        # clean-up; the process ends by the signal itself, as with no handler.
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)
        return
    if _state["signal"] is None:
        _state["signal"] = signum
    request_stop(signal.Signals(signum).name, grace=not _state["patient"])


def route_signals(patient: bool = True) -> dict:
    """Route SIGINT and SIGTERM to the stop request (``patient``: each one the same request,
    with no deadline; else a node's: the second ends the process, the first gives it
    :data:`GRACE_S`).

    Returns
    -------
    dict
        The handlers replaced, for :func:`restore_signals`; empty outside the main thread,
        where Python lets no one install handlers.
    """
    if threading.current_thread() is not threading.main_thread():
        return {}
    _state["patient"] = patient
    return {sig: signal.signal(sig, _on_signal) for sig in _SIGNALS}


def restore_signals(previous: dict) -> None:
    """Put back the handlers :func:`route_signals` replaced."""
    for sig, handler in previous.items():
        signal.signal(sig, handler)


def install(name: str, patient: bool = False) -> None:
    """A launched process's stopping: SIGINT and SIGTERM ask it to stop
    (:func:`route_signals`), and so does the launcher's death. Call once, early in
    ``main``, from the main thread.
    """
    signal.signal(signal.SIGALRM, signal.SIG_DFL)
    route_signals(patient)
    fd = _lifeline_fd()
    if _LIBC is not None and os.environ.get(LAUNCHER_ENV):
        signal.signal(PDEATH_SIGNAL, lambda *_: _launcher_died())
        _LIBC.prctl(_PR_SET_PDEATHSIG, PDEATH_SIGNAL)
        if str(os.getppid()) != os.environ[LAUNCHER_ENV]:
            _launcher_died()
    if fd is not None:
        threading.Thread(target=_watch, args=(name, fd), name="dualarm-lifeline", daemon=True).start()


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


def _launcher_died() -> None:
    request_stop("launcher gone")
    _state["why"] = "launcher gone"


def _watch(name: str, fd: int) -> None:
    while os.read(fd, 1) != b"":  # nothing is ever written: this returns at end-of-file
        pass
    _launcher_died()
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
