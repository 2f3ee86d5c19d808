"""The lockstep start: the first state is stepped (plant) or answered (controller) only once
every observer has matched the node's own writers.

Discovery is per process: a monitor the plant has seen may not have matched the controller's
writers yet (measured: run_all's monitor missing the first 3-4 s of /controller/state until
the next participant announcement), and DDS matching is not symmetric. So each node checks
its own writers, and the checks must have held for :data:`~.topics.MATCH_SETTLE_S`.
"""

from __future__ import annotations

import time

from .topics import MATCH_SETTLE_S


class StartGate:
    """Open once every check has held for :data:`~.topics.MATCH_SETTLE_S` in a row.

    Parameters
    ----------
    checks : sequence of callables
        Each returns whether one condition holds (a writer's subscriber count); none: the
        gate is open from the start.
    latch : bool
        Once open, stay open (the controller); else a failed check closes it again (the
        plant, which offers state 0 until the first command).
    """

    def __init__(self, checks=(), latch: bool = True):
        self.checks = tuple(checks)
        self.latch = latch
        self.open = not self.checks
        self._since = None

    def poll(self) -> bool:
        """Look at the checks now; whether the gate is open."""
        if (self.open and self.latch) or not self.checks:
            return True
        if not all(check() for check in self.checks):
            self._since, self.open = None, False
            return False
        now = time.monotonic()
        if self._since is None:
            self._since = now
        self.open = now - self._since >= MATCH_SETTLE_S
        return self.open


def subscribed_by(node, pub, name: str) -> bool:
    """Whether the node named ``name`` (fully qualified) subscribes to ``pub``'s topic, as
    ``node``'s graph sees it; always true for ``name`` empty.

    A subscriber count cannot say which observer matched: the controller and the viz also
    read the plant's streams, so a count was met while the recorder had not yet matched
    /joint_states, and the bag missed state 0."""
    if not name:
        return True
    for info in node.get_subscriptions_info_by_topic(pub.topic_name):
        ns = info.node_namespace.rstrip("/")
        if f"{ns}/{info.node_name}" == name:
            return True
    return False
