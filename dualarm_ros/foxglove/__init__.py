"""The Foxglove bridge: the live graph over the Foxglove WebSocket protocol.

``python -m dualarm_ros.foxglove [--port 8765] [--host 127.0.0.1]`` (``run_all --foxglove``).

* :mod:`.bridge` -- topics to channels (CDR bytes, ``ros2msg`` schemas), the receive loop, ``main``
* :mod:`.proxy` -- one public port for both subprotocol names (``foxglove.sdk.v1``, ``foxglove.websocket.v1``);
  the clients' parameter requests kept from the sdk
* :mod:`.frames` -- the WebSocket frames the proxy reads: message boundaries, the clients' text messages
* :mod:`.parameters` -- Foxglove's parameters capability: the clients' requests queued and answered, off the sdk's threads
* :mod:`.graph_parameters` -- the graph nodes' ROS parameters through their services, read, kept and set
* :mod:`.text_messages` -- the protocol's JSON text messages: a client's request read, status and values written
* :mod:`.param_values` -- Foxglove parameter names and values to and from ROS
* :mod:`.layout` -- a scenario's layout (``config/foxglove/dualarm.json``: the paper's), the 3D view on its cell
"""
