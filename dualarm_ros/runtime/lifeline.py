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
SIGTERMs per child), and a second SIGTERM ends a process at once. Either way a stopping process that has not exited within
:data:`GRACE_S` (a middleware teardown that hangs) ends with ``os._exit``.

One daemon thread blocks in ``select`` on the lifeline and a self-pipe: no polling, no
wake-ups, nothing for the 1 kHz loop to share its CPU with.
"""

from __future__ import annotations

import ctypes
import os
import select
import signal
import sys
import threading

#: Environment variables the launcher sets for its children.
LIFELINE_ENV = "DUALARM_LIFELINE_FD"
LAUNCHER_ENV = "DUALARM_LAUNCHER_PID"

#: How long a process that was asked to stop may take to exit before it is ended.
GRACE_S = 8.0

_state = {"stop": False, "signals": 0, "why": None}
_wake = {"w": None}


def stop_requested() -> bool:
    """Whether a signal or the launcher's death has asked this process to stop."""
    return _state["stop"]


def request_stop(why: str) -> None:
    """Ask the process to stop (lock-free: safe in a signal handler and from any thread)."""
    if not _state["stop"]:
        _state["why"] = why
        _state["stop"] = True
    w = _wake["w"]
    if w is not None:
        try:
            os.write(w, b"s")
        except OSError:
            pass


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
    """SIGINT/SIGTERM set the stop flag; watch the launcher; enforce the grace period.

    ``on_stop`` (if given) is called from the watcher thread once a stop is requested (a
    recorder sets its own stop flag with it); ``signals=False`` leaves the signal handlers
    to the caller. Call once, early in ``main``.
    """
    if signals:
        signal.signal(signal.SIGINT, _on_signal)
        signal.signal(signal.SIGTERM, _on_signal)
    r, w = os.pipe()
    _wake["w"] = w
    fd = _lifeline_fd()
    if _LIBC is not None and os.environ.get(LAUNCHER_ENV):
        signal.signal(PDEATH_SIGNAL, lambda *_: request_stop("launcher gone"))
        _LIBC.prctl(_PR_SET_PDEATHSIG, PDEATH_SIGNAL)
        if str(os.getppid()) != os.environ[LAUNCHER_ENV]:
            request_stop("launcher gone before start")
    threading.Thread(target=_watch, args=(name, fd, r, on_stop), name="dualarm-lifeline",
                     daemon=True).start()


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


def _watch(name: str, fd: int | None, wake_r: int, on_stop) -> None:
    fds = [wake_r] + ([fd] if fd is not None else [])
    while True:
        if _state["stop"]:
            break
        ready, _, _ = select.select(fds, [], [])
        if (fd in ready and os.read(fd, 1) == b"") or _state["why"] == "launcher gone":
            # The lifeline closed, or the parent-death signal came first.
            request_stop("launcher gone")
            _state["why"] = "launcher gone"
            say_if_orphaned(name)
            break
        if wake_r in ready:
            os.read(wake_r, 64)
    if on_stop is not None:
        on_stop()
    # The process has GRACE_S to exit by itself (the wake pipe is read again so a later
    # request does not spin this loop).
    select.select([], [], [], GRACE_S)
    print(f"[{name}] still running {GRACE_S:g} s after it was asked to stop "
          f"({_state['why']}); ending it", file=sys.stderr, flush=True)
    os._exit(0 if _state["why"] in ("SIGINT", "SIGTERM") else 3)


def say_if_orphaned(name: str) -> None:
    """Log (once) that the launcher is gone, if it is: from the watcher, or from ``main``
    on its way out when the signal's stop won the race."""
    if (_state["why"] in ("launcher gone", "launcher gone before start") or _launcher_gone()) \
            and not _state.get("said"):
        _state["said"] = True
        print(f"[{name}] the launcher (pid {os.environ.get(LAUNCHER_ENV, '?')}) is gone; stopping",
              file=sys.stderr, flush=True)


def _launcher_gone() -> bool:
    # (Not proof alone: while the launcher's threads die one by one, its children are
    # handed between them and getppid() still names the dying launcher.)
    pid = os.environ.get(LAUNCHER_ENV)
    return bool(pid) and str(os.getppid()) != pid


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
