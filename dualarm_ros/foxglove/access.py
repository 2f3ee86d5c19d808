"""Who may connect to the bridge, and how much one client may ask of it.

A browser lets any web page open ``ws://localhost:8765``, and the Foxglove protocol has no
authentication. So the proxy (:mod:`.proxy`) checks the ``Origin`` header of each upgrade
request against an allow-list before anything reaches the sdk:

* no ``Origin`` at all: a desktop app or a script (browsers always send one), allowed;
* the hosted apps, :data:`DEFAULT_ORIGINS`: the Foxglove app (``https://app.foxglove.dev``)
  and Lichtblick's (``https://lichtblick-suite.github.io/lichtblick/``, whose origin is
  ``https://lichtblick-suite.github.io``, shared with the other pages of that GitHub
  organisation);
* whatever the user adds (``--foxglove-allow-origin ORIGIN``, repeatable).

Everything else, ``http://localhost:<port>`` included, is refused with HTTP 403 and one
log line naming the origin and the option that would allow it: a page on a localhost port
is whatever local web server runs there (a notebook, a development server, a tool's help
pages), not the user's viewer. ``null`` (sandboxed frames, ``data:`` pages) cannot be allowed.

The limits, each refused with a reason the client sees: :data:`MAX_CONNECTIONS` open
connections (HTTP 503), :data:`MAX_CLIENT_MESSAGE` bytes in one client message (close code
1009), :data:`MAX_SUBSCRIPTIONS` subscriptions per client (an error status, the subscribe
dropped).
"""

from __future__ import annotations

import re

from .text_messages import client_request

#: Origins allowed besides a request without one.
DEFAULT_ORIGINS = ("https://app.foxglove.dev", "https://lichtblick-suite.github.io")
#: Open client connections (counted from the TCP accept); one more gets HTTP 503.
MAX_CONNECTIONS = 16
#: Bytes of one client message (a frame, or a fragmented message in all); a larger one ends
#: the connection with close code 1009. A client sends JSON requests of a few hundred bytes;
#: the bridge offers no client publishing.
MAX_CLIENT_MESSAGE = 1 << 20
#: Subscription ids one client may hold at once (every topic of an 8-arm graph is about 40).
MAX_SUBSCRIPTIONS = 128

_ORIGIN = re.compile(r"[a-z][a-z0-9+.-]*://[^/\s?#]*")


def check_origin(text: str) -> str:
    """``text`` as an allow-list entry (lower case), or ValueError naming it and the form.

    >>> check_origin("http://localhost:8080")
    'http://localhost:8080'
    >>> check_origin("https://example.org/app")
    Traceback (most recent call last):
    ...
    ValueError: --foxglove-allow-origin 'https://example.org/app': allowed an origin, scheme://host[:port], no path
    """
    value = text.strip().lower()
    if not _ORIGIN.fullmatch(value):
        raise ValueError(f"--foxglove-allow-origin {text!r}: allowed an origin, scheme://host[:port], no path")
    return value


def origin_of(head: bytes) -> tuple[bool, str | None]:
    """``(whether there is exactly one Origin header or none, its value)`` of an upgrade request.

    >>> origin_of(b"GET / HTTP/1.1\\r\\nOrigin: https://app.foxglove.dev\\r\\n\\r\\n")
    (True, 'https://app.foxglove.dev')
    >>> origin_of(b"GET / HTTP/1.1\\r\\nHost: x\\r\\n\\r\\n")
    (True, None)
    >>> origin_of(b"GET / HTTP/1.1\\r\\norigin: a://b\\r\\nOrigin: c://d\\r\\n\\r\\n")[0]
    False
    """
    found = [line.partition(b":")[2].strip().decode("latin-1")
             for line in head.split(b"\r\n")[1:] if line.partition(b":")[0].strip().lower() == b"origin"]
    return len(found) <= 1, found[0] if found else None


class OriginPolicy:
    """The allow-list: :data:`DEFAULT_ORIGINS` plus ``extra`` (checked by :func:`check_origin`).

    >>> p = OriginPolicy(["http://localhost:8080"])
    >>> p.allows(None), p.allows("https://app.foxglove.dev"), p.allows("http://localhost:8080")
    (True, True, True)
    >>> p.allows("http://localhost:3000"), p.allows("null"), p.allows("https://evil.example")
    (False, False, False)
    """

    def __init__(self, extra=()):
        self.allowed = frozenset(DEFAULT_ORIGINS) | {check_origin(o) for o in extra}

    def allows(self, origin: str | None) -> bool:
        return origin is None or origin.strip().lower() in self.allowed


def http_refusal(status: int, reason: str, text: str) -> bytes:
    """A complete HTTP answer that refuses an upgrade, with ``text`` as its body.

    >>> http_refusal(403, "Forbidden", "no").split(b"\\r\\n")[0]
    b'HTTP/1.1 403 Forbidden'
    """
    body = (text + "\n").encode()
    return (f"HTTP/1.1 {status} {reason}\r\nContent-Type: text/plain; charset=utf-8\r\n"
            f"Content-Length: {len(body)}\r\nConnection: close\r\n\r\n").encode() + body


class Subscriptions:
    """The subscription ids one client holds, counted from its ``subscribe`` and
    ``unsubscribe`` messages; :meth:`refusal` says why a subscribe is dropped, or None.

    >>> s = Subscriptions(limit=2)
    >>> s.refusal(b'{"op":"subscribe","subscriptions":[{"id":1,"channelId":5},{"id":2,"channelId":6}]}')
    >>> s.refusal(b'{"op":"subscribe","subscriptions":[{"id":3,"channelId":7}]}')
    'subscribe refused: this client holds 2 subscriptions and asked for 1 more (at most 2 per client)'
    >>> s.refusal(b'{"op":"unsubscribe","subscriptionIds":[1]}')
    >>> sorted(s.ids)
    [2]
    """

    def __init__(self, limit: int | None = None):
        self.limit = MAX_SUBSCRIPTIONS if limit is None else limit
        self.ids: set = set()

    def refusal(self, payload: bytes) -> str | None:
        got = client_request(payload, b"subscri")
        if got is None:
            return None
        op, msg = got
        if op == "subscribe" and isinstance(msg.get("subscriptions"), list):
            new = {s.get("id") for s in msg["subscriptions"] if isinstance(s, dict)} - self.ids
            new = {i for i in new if isinstance(i, int)}
            if len(self.ids) + len(new) > self.limit:
                return (f"subscribe refused: this client holds {len(self.ids)} subscriptions and asked for "
                        f"{len(new)} more (at most {self.limit} per client)")
            self.ids |= new
        elif op == "unsubscribe" and isinstance(msg.get("subscriptionIds"), list):
            self.ids -= {i for i in msg["subscriptionIds"] if isinstance(i, int)}
        return None
