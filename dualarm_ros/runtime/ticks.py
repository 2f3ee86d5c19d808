"""When plant and controller act: their tick policies, on the wall clock and in lockstep.

The plant (:class:`PlantTicks`): on the wall clock it steps on a drift-free deadline loop,
integrating the period that just ended with the command that arrived during it, and when
behind (the machine stalled) paces its catch-up on the answers (``graph.catch_up_wait``); in
lockstep it offers state 0 until the first command, steps when the command for the current
state arrives, and steps on by itself at about real time once no command came for
``graph.lockstep_timeout``.

The controller (:class:`ControllerTicks`):

on the wall clock tick k opens on the deadline loop ``graph.controller_phase`` after plant period
k starts and computes as soon as state k and the wrench sample it pairs with are in; a tick
whose state never came before the next one opened is late (the plant holds the previous
command), and with no new state for ``graph.state_timeout`` the controller stops commanding.
In lockstep a tick computes as soon as its state, its wrench sample and the reference for its
time have all arrived, once the start gate (:mod:`.lockstep`) is open.

Each is a mixin of its node: it reads the node's inputs, counters and clock (``epoch_ns``,
``dt_ns``) and calls its physics (the plant's ``step`` and ``publish``) or its
``_safe_compute(k, qs, qds, F_e, stamp_ns, now_ns)`` (the controller's).
"""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticStatus

from dualarm_sim.ticks import NS_PER_S, tick_of

from .idle import log_later
from .topics import REOFFER_S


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


#: A caught-up tick, from its start to the next, takes at most this fraction of a period
#: waiting for its answer included (unless stepping and publishing alone take longer), so a
#: catch-up gains at least a fifth of a period per tick and ends.
CATCH_UP_PACE = 0.8


class PlantTicks:
    """The plant node's tick policy (a mixin; see the module)."""

    # ------------------------------------------------------------ wall clock
    def catch_up_hold(self) -> int:
        """Paced catch-up: the wall time before which the next tick must not fire, or 0.

        On time, the next deadline is a period after the state went out and this never
        holds it back. Behind the wall clock (the machine stalled), missed ticks run back
        to back, but each waits up to graph.catch_up_wait for the command answering the
        state just published (the controller was stalled too and answers each in turn),
        instead of integrating them all with one held command and tripping the watchdog.
        Not while in the safe hold: without a controller the plant catches up at once.
        A tick less than a period behind waits at most until half a period past its
        deadline, leaving the other half for the loop's wake-up: a traced run had a tick
        0.6 ms late held 0.6 ms more, then woken 0.3 ms late, so it started 1.2 ms late.
        Only ticks a period or more behind are paced in full, and never past
        :data:`CATCH_UP_PACE` of a period after the tick began: the wait comes on top of the
        tick's own work (stepping, publishing), and on a loaded machine, or over a network,
        that work plus a full wait took more than a period, so the plant never caught up
        (measured on two hosts over UDP, one core busy beside them: 0.4-1.2 s behind for the
        whole run; with the cap, within 0.7 ms).
        """
        cmd = self.cmd
        if self.holding or cmd is None or cmd[0] >= self.k or not self.published_wall:
            return 0
        k_pub, wall = self.published_wall[-1]
        if k_pub != self.k:
            return 0
        hold = min(wall + self.catch_up_wait_ns, self.tick_started_ns + int(CATCH_UP_PACE * self.dt_ns))
        due = self.epoch_ns + (self.k + 1) * self.dt_ns  # the held tick is k + 1
        if wall < due + self.dt_ns:  # less than a period behind: at most half a period more
            return min(hold, due + self.dt_ns // 2)
        return hold

    def wall_tick(self, k: int, now_ns: int) -> None:
        self.tick_started_ns = now_ns
        self.tick_late_ns.append(now_ns - (self.epoch_ns + k * self.dt_ns))
        if k > 0:
            self.step()
        self.publish(k - 1)

    # -------------------------------------------------------------- lockstep
    def step_and_publish(self) -> None:
        self.step()
        self.publish_clock(self.k)
        self.publish(self.k - 1)
        if self.k >= self.n_steps:
            self.finished = True
            self.finished_wall_ns = time.time_ns()
            self.diagnostics.publish_now()  # the final counts, for the recorder
            self.get_logger().info(f"lockstep run finished at t = {self.k * self.dt:.3f} s")

    def lockstep_watch(self) -> None:
        if self.finished:
            return
        if self.k == 0:
            # Until the first command: offer state 0 again every REOFFER_S, for a controller
            # whose own writers had not seen every observer yet (it ignores duplicates); the
            # keep-all streams make a reader that matched us late get state 0 all the same.
            if self.start_gate.poll() and time.monotonic() - self.waiting_since > (REOFFER_S if self.started
                                                                                  else 0.0):
                self.started = True
                if not self.offered_wall_ns:
                    self.offered_wall_ns = time.time_ns()
                self.publish(-1)
                self.waiting_since = time.monotonic()
            return
        waited = time.monotonic() - self.waiting_since
        if waited > self.scenario.graph.lockstep_timeout:
            # The controller is gone: keep time moving at about real time, under the watchdog.
            if not self.free_running:
                self.free_running = True
                self.get_logger().warn(f"no command for {waited:.2f} s of wall time in lockstep; "
                                       "stepping on our own (watchdog applies)")
            for _ in range(10):  # ten periods per 10 ms watch: about real time
                if self.finished:
                    break
                self.step_and_publish()
        elif self.free_running and waited < 0.02:
            self.free_running = False
