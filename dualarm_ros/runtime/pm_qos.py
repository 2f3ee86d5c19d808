"""Keep idle CPUs awake for a wall-clock run (``run_all --idle-poll``): the kernel's PM QoS
CPU-latency request.

A 1 kHz loop sleeps most of each period. When its CPU has nothing else to do, the kernel
puts it into an idle state, and the loop's timer has to wake the CPU first. On bare metal
that costs microseconds. On a virtual machine whose idle CPUs halt (``haltpoll``), the
halted virtual CPU waits for the *host* to run it again, and on a busy host that took up
to several milliseconds here. Traced on this machine (ftrace, 2026-12-14): a timer
that expired on time, then 1.5-1.9 ms with no event at all on that CPU before the woken
plant ran.

Writing a 32-bit 0 to ``/dev/cpu_dma_latency`` and keeping the file open asks the kernel
for a CPU wake-up latency of 0 µs: the idle governor then polls instead of halting. This
is what cyclictest does by default and what real-time robot setups do. The request
lasts while the file is open, so it ends when the process that holds it exits, however
it exits. Nothing persists.

The cost: an idle CPU spins instead of sleeping (power on a laptop, host CPU on a VM).
It needs write access to the device (root, or a udev rule); without it this is silently
not done, as SCHED_FIFO is.

Measured on this project's 2-vCPU test VM (2026-12-14), where it is **off by default**:

- a plain 1 kHz loop alone (``python -m dualarm_ros.perf.loop_floor --spin --duration 15``,
  SCHED_FIFO), two pairs: without the request 3 and 5 stalls of at least 1 ms (up to
  3.3 ms); with it 0 and 0 (period error max 0.43 and 0.34 ms);
- the whole graph (``run_all --clock wall --duration 30``), three interleaved pairs: plant
  ticks more than 1 ms late 289, 109, 149 with it against 22, 176, 41 without. With both
  virtual CPUs always busy, the host took them away more often (traced: no event at all on
  a polling CPU for 3 ms, then the loop's timer, 3 ms late).

So it is ``run_all --idle-poll``, for machines whose idle states cost latency (bare metal
with deep C-states, a VM that does not penalise busy vCPUs): measure with
``python -m dualarm_ros.bench --idle-poll`` against the default.
"""

from __future__ import annotations

import os
import struct

#: The kernel's PM QoS CPU-latency device (Documentation/power/pm_qos_interface.rst).
DEVICE = "/dev/cpu_dma_latency"


def hold_idle_poll(path: str = DEVICE, latency_us: int = 0) -> int | None:
    """Request a CPU wake-up latency of ``latency_us`` µs for as long as this process runs.

    Returns the open file descriptor that holds the request (close it to release it
    early), or None where the device is missing or not writable.
    """
    if latency_us < 0:
        raise ValueError(f"latency_us = {latency_us} is not allowed: a latency is >= 0 µs")
    try:
        fd = os.open(path, os.O_WRONLY)
    except OSError:
        return None
    try:
        os.write(fd, struct.pack("i", int(latency_us)))
    except OSError:
        os.close(fd)
        return None
    return fd


def release(fd: int | None) -> None:
    """Release a request made by :func:`hold_idle_poll` (a no-op for None)."""
    if fd is not None:
        try:
            os.close(fd)
        except OSError:
            pass
