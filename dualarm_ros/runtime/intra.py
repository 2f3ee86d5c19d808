"""Intra-process hand-over: the loop's 1 kHz streams between nodes of one process, by call.

What rclcpp's intra-process communication does for C++ nodes in one component container.
In the composed graph on the wall clock (``run_all``'s default there,
``python -m dualarm_ros.nodes.compose --intra``) the plant hands each state and wrench
sample to the controller beside it, the controller hands each command back, and the
reference hands each window over, as calls on one thread. Every message still goes out on
its standard topic, pre-serialized, for every other reader (the recorder, viz, the
Foxglove bridge, ``ros2 topic echo``): only the nodes of this process stop reading each
other through the middleware.

What it buys: no wait-set wake-up, take and decode per message between plant and
controller, no early wake-up and spin to meet a deadline that another process publishes
into, and no watchdog hold when the machine stalls: plant and controller stall together
and catch up together, tick by tick, each tick with its own command. A tick of the
composed graph is the lockstep's step on the wall clock: state k, then command k, then
the integration of period k with it.

What it does not do: the plant follows only the controller beside it (a controller in
another process is not heard; run ``--no-compose`` for that), and a node of this process
cannot be restarted alone.
"""

from __future__ import annotations


class IntraProcess:
    """The hub the composed nodes register with; each hand-over is one method call.

    The nodes call it from the loop thread only (``runtime/loop.spin_with_deadlines``), so
    it holds no lock.
    """

    def __init__(self):
        self.plant = None
        self.controller = None
        self.reference_node = None
        self.collected = None  # key -> list of serialized messages (run_all's collector)

    def state(self, stamp_w: int, forces, stamp: int, positions, velocities) -> None:
        """The plant published the wrench samples stamped ``stamp_w`` and the state stamped ``stamp``:
        the reference sends the window that is due by plant time, then the controller answers."""
        ref = self.reference_node
        if ref is not None:
            ref.poll()
        ctrl = self.controller
        if ctrl is not None:
            ctrl.take_intra(stamp_w, forces, stamp, positions, velocities)

    def command(self, stamp: int, taus) -> None:
        """The controller published the command answering the state stamped ``stamp``."""
        plant = self.plant
        if plant is not None:
            plant.take_intra(stamp, taus)

    def reference(self, first: int, knots, forces) -> None:
        """The reference published a window: knots ``first ..`` of x_d (each ``(x, v, a)``)
        and the F_Id points ``(tick, values)``, as the controller would decode them."""
        ctrl = self.controller
        if ctrl is not None:
            ctrl.windows.take_intra(first, knots, forces)

    def collect(self, key: str, data: bytes) -> None:
        """A serialized message for run_all's summary (``nodes/collector.collector_node``)."""
        got = self.collected
        if got is not None and key in got:
            got[key].append(data)
