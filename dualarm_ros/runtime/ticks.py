"""When the controller computes: its tick policy, on the wall clock and in lockstep.

Wall clock: tick k opens on the deadline loop ``graph.controller_phase`` after plant period
k starts and computes as soon as state k and the wrench sample it pairs with are in; a tick
whose state never came before the next one opened is late (the plant holds the previous
command), and with no new state for ``graph.state_timeout`` the controller stops commanding.
Lockstep: a tick computes as soon as its state, its wrench sample and the reference for its
time have all arrived, once the start gate (:mod:`.lockstep`) is open.

:class:`ControllerTicks` is a mixin of the controller node: it reads the node's inputs
(``inputs``, ``windows``), counters and clock (``epoch_ns``, ``dt_ns``), and calls its
``_safe_compute(k, qs, qds, F_e, stamp_ns, now_ns)``.
"""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticStatus

from .idle import log_later
from .stamps import NS_PER_S, tick_of


class ControllerTicks:
    """The controller node's tick policy (a mixin; see the module)."""

    def _tick_of_ns(self, ns: int) -> int:
        return tick_of(ns, self.epoch_ns, self.dt_ns)

    def _ahead(self, k: int, margin: int) -> bool:
        """Whether tick k is over ``margin`` ahead of the present: now's tick (or the newest
        computed, if later); in lockstep, none before a state, then the newest state's plus the
        wall time since (a plant without commands steps on at about real time)."""
        if not self.lockstep:
            return self.epoch_known and k > max(self._tick_of_ns(time.time_ns()), self.k_done) + margin
        st = self.inputs.newest_state
        return st is not None and k > st[0] + (time.time_ns() - self.state_rx_ns) // self.dt_ns + margin

    def try_lockstep(self) -> None:
        st = self.inputs.newest_state
        if st is None or st[0] <= self.k_done:
            return
        if not self.start_gate.poll():  # checked on each offer of state 0 (topics.REOFFER_S)
            return
        k, (qs, qds, stamp_ns) = st
        F_e = self.inputs.wrench_for(k, exact=True)
        if F_e is None or not self.windows.covers(k):
            return
        if k <= self.k_done:  # computed already, from a window windows.covers just applied
            return
        now = time.time_ns()
        self.timing.tick_wall_ns.append(now)
        self.ticks += 1
        if not self._safe_compute(k, qs, qds, F_e, stamp_ns, now):
            return
        self._set_status(DiagnosticStatus.OK, "running (lockstep)")
        if k == self.n_steps:  # the plant's last state: report the final counts (recorders compare them)
            self.diagnostics.publish_now()

    def wall_tick(self, k_tick: int, now_ns: int) -> None:
        """Tick ``k_tick`` opens: compute now if state k_tick is in, else as soon as it arrives.

        A tick whose state never came before the next one opened is counted as
        ``state_late`` (the plant then holds the previous command).
        """
        self.timing.tick_wall_ns.append(now_ns)
        self.ticks += 1
        if self.pending is not None:
            # The last tick's inputs never all came: answer what is there, late.
            self.state_late += 1
            st = self.inputs.newest_state
            if st is not None and st[0] > self.k_done:
                self.run_tick(now_ns)
        self.pending = k_tick
        if self.inputs.newest_state is None:
            return
        # Stale means no new state for a while (the plant is gone or cut off), by arrival,
        # not by stamp: a plant catching up after a stall sends states with old stamps,
        # one by one, and waits for their answers.
        age = now_ns - self.state_rx_ns
        if age > self.scenario.graph.state_timeout * NS_PER_S:
            self.pending = None
            if not self.stale:
                self.stale = True
                log_later(self, "error", f"no new state for {age / 1e6:.1f} ms (> graph.state_timeout): "
                                        "stopped commanding")
            self._set_status(DiagnosticStatus.ERROR, f"stale state (none new for {age / 1e6:.0f} ms): "
                                                     "not commanding")
            return
        if self.stale:
            self.stale = False
            log_later(self, "info", "fresh state again: commanding")
        if self.inputs.ready(k_tick):  # state k_tick (or newer) and the wrench it pairs with
            self.run_tick(now_ns)

    def after_drain(self) -> None:
        """After a pass over the inputs: answer a state whose tick has passed, if it is new.

        Such a state is late: a newer tick is pending. After the machine stalled, the plant
        catches up by publishing the missed states one by one and waiting briefly for each
        answer (plant ``catch_up_hold``), so answering them, in turn, keeps the loop closed
        through the catch-up. Only the newest state of a pass is answered, so a backlog
        (this process stalled alone) costs one computation per pass, not one per state.
        """
        st, pending = self.inputs.newest_state, self.pending
        if (pending is None or st is None or st[0] >= pending or st[0] <= self.k_done
                or self.lockstep or not self.inputs.ready(st[0])):
            return
        self.late_answered += 1
        self.run_tick(time.time_ns(), keep_pending=True)

    def run_tick(self, now_ns: int, keep_pending: bool = False) -> None:
        """Compute and publish the command for the newest state (the pending tick's, or with
        ``keep_pending`` a late one, the pending tick still waiting for its own)."""
        if not keep_pending:
            self.pending = None
        k, (qs, qds, stamp_ns) = self.inputs.newest_state
        if k <= self.k_done:
            return
        F_e = self.inputs.wrench_for(k, exact=False)
        if F_e is None or not self.windows.covers(k):
            self.no_reference += 1
            self._set_status(DiagnosticStatus.WARN, "waiting for wrench or reference")
            return
        if not self._safe_compute(k, qs, qds, F_e, stamp_ns, now_ns):
            return
        cost = time.time_ns() - now_ns
        if cost > self.dt_ns:
            self.overruns += 1
        self._set_status(DiagnosticStatus.OK, "running")

    def _set_status(self, level, msg: str) -> None:
        self.status_level, self.status_msg = level, msg
