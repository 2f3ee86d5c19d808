"""The Foxglove protocol's JSON text messages: a client's request read, the bridge's
``status`` and ``parameterValues`` written.

The proxy (:mod:`.proxy`, :mod:`.access`) and the parameter service (:mod:`.parameters`)
each look at a client's text messages for the few operations they answer; both read them
with :func:`client_request`, which costs a substring test for every other message.
"""

from __future__ import annotations

import json
from dualarm_sim import json_text


def client_request(payload: bytes, marker: bytes) -> tuple[str | None, dict] | None:
    """``(op, message)`` of a client's text message that holds ``marker``; None for one
    without it or not JSON (left to the sdk). ``op`` is None for JSON that is no object
    or has no ``op``.

    >>> client_request(b'{"op":"getParameters","parameterNames":[]}', b"arameter")
    ('getParameters', {'op': 'getParameters', 'parameterNames': []})
    >>> client_request(b'{"op":"subscribe"}', b"arameter") is None, client_request(b'{"arameter', b"arameter")
    (True, None)
    >>> client_request(b'["arameter"]', b"arameter")
    (None, ['arameter'])
    """
    if marker not in payload:
        return None
    try:
        msg = json.loads(payload)
    except ValueError:
        return None
    return (msg.get("op") if isinstance(msg, dict) else None), msg


def _send(conn, msg: dict) -> None:
    conn.send_text(json_text.dumps(msg, separators=(",", ":")))


def send_status(conn, message: str, level: int, status_id: str | None = None) -> None:
    """A ``status`` message to the client of ``conn`` (``level`` 0 info, 1 warning, 2 error)."""
    msg = {"op": "status", "level": level, "message": message}
    if status_id is not None:
        msg["id"] = status_id
    _send(conn, msg)


def send_parameter_values(conn, params: list[dict], request_id) -> None:
    """A ``parameterValues`` message (the answer to request ``request_id``, or an update
    when it is None)."""
    msg = {"op": "parameterValues", "parameters": params}
    if request_id is not None:
        msg["id"] = request_id
    _send(conn, msg)
