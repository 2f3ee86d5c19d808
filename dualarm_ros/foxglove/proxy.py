"""The front server: one public port for both names of the Foxglove WebSocket protocol,
and the parameter requests answered apart from the sdk.

The Foxglove app and foxglove_bridge 3.x offer the subprotocol ``foxglove.sdk.v1``;
Lichtblick before its December 2025 release, the ``@foxglove/ws-protocol`` client and
roslibjs-foxglove offer only ``foxglove.websocket.v1``, the same protocol under its old
name. foxglove-sdk 0.30's server accepts the first and refuses the second with HTTP 400
(measured with both names and the websockets client: ``tests/test_foxglove.py``).

So the sdk's server listens on an ephemeral port of 127.0.0.1 only, and this proxy owns
the public port. It reads the client's HTTP upgrade request, offers the sdk the name it
accepts in place of the old one (and no extension, so no frame is compressed), and writes
the old name back into the sdk's ``101 Switching Protocols`` answer, so each client gets
the name it asked for.

After the handshake it relays the sdk's frames to the client as they come, reading only
their headers (:class:`.frames.Boundaries`: where one message ends and the next begins);
no payload is decoded, copied or re-encoded. From the client it passes every message on
but the parameter requests, which its handler takes (:class:`.frames.ClientMessages`,
:class:`.parameters.ParameterService`); the handler's answers, from any thread
(:meth:`Connection.send_text`), go into that client's stream between two of the sdk's
messages. So no parameter request ever reaches the sdk's callbacks, which run in the
client's connection task and would hold its messages back while they ran.

Before any of that, the upgrade request must pass :mod:`.access`: an ``Origin`` on the
allow-list or none (else HTTP 403), fewer than ``MAX_CONNECTIONS`` open (else 503). After
it, a client message over ``MAX_CLIENT_MESSAGE`` bytes ends the connection (close code
1009), and a subscribe past ``MAX_SUBSCRIPTIONS`` is dropped with an error status.

A client that stalls fills its socket; the relay then stops reading from the sdk (one
64 KiB read at a time per connection), and the sdk's per-client backlog drops that
client's oldest data messages. Nothing waits on the client but its own connection.
"""

from __future__ import annotations

import asyncio
import sys
import threading

from .access import MAX_CLIENT_MESSAGE, MAX_CONNECTIONS, OriginPolicy, Subscriptions, http_refusal, origin_of
from .frames import Boundaries, ClientMessages, MessageTooBig, close_frame, text_frame
from .text_messages import send_status

SDK_SUBPROTOCOL = "foxglove.sdk.v1"
LEGACY_SUBPROTOCOL = "foxglove.websocket.v1"
SUBPROTOCOLS = (SDK_SUBPROTOCOL, LEGACY_SUBPROTOCOL)

#: An upgrade request or answer longer than this is refused (browsers send about 1 KiB).
MAX_HEAD = 16384
#: How long a client may take to send its upgrade request (s).
HANDSHAKE_TIMEOUT_S = 10.0
#: How long a refused client's data is still read before its socket closes (s).
CLOSE_WAIT_S = 2.0
_CHUNK = 65536
_HEADER = b"sec-websocket-protocol"
_EXTENSIONS = b"sec-websocket-extensions"


def _split_head(head: bytes) -> list[bytes]:
    return head[:-4].split(b"\r\n") if head.endswith(b"\r\n\r\n") else head.split(b"\r\n")


def _join_head(lines: list[bytes]) -> bytes:
    return b"\r\n".join(lines) + b"\r\n\r\n"


def rewrite_request(head: bytes) -> tuple[bytes, bool]:
    """The upgrade request with ``foxglove.websocket.v1`` offered as ``foxglove.sdk.v1``, and
    no extension offered (the relay reads the frames: none may be compressed).

    Returns the request to forward and whether the name was rewritten (the client offered
    the old name and not the new one). Header names are matched case-insensitively.

    >>> req = b"GET / HTTP/1.1\\r\\nHost: x\\r\\nSec-WebSocket-Protocol: foxglove.websocket.v1\\r\\n\\r\\n"
    >>> out, legacy = rewrite_request(req)
    >>> legacy, b"Sec-WebSocket-Protocol: foxglove.sdk.v1\\r\\n" in out
    (True, True)
    >>> rewrite_request(req.replace(b"websocket.v1", b"sdk.v1"))[1]
    False
    >>> b"deflate" in rewrite_request(req[:-2] + b"Sec-WebSocket-Extensions: permessage-deflate\\r\\n\\r\\n")[0]
    False
    """
    lines = [line for line in _split_head(head)
             if line.partition(b":")[0].strip().lower() != _EXTENSIONS or not line.partition(b":")[1]]
    offered = []
    for line in lines[1:]:
        name, sep, value = line.partition(b":")
        if sep and name.strip().lower() == _HEADER:
            offered += [v.strip().decode("latin-1") for v in value.split(b",") if v.strip()]
    if LEGACY_SUBPROTOCOL not in offered or SDK_SUBPROTOCOL in offered:
        return _join_head(lines), False
    out = [lines[0]]
    for line in lines[1:]:
        name, sep, value = line.partition(b":")
        if sep and name.strip().lower() == _HEADER:
            names = [v.strip() for v in value.split(b",") if v.strip()]
            names = [SDK_SUBPROTOCOL.encode() if v == LEGACY_SUBPROTOCOL.encode() else v for v in names]
            line = name + b": " + b", ".join(names)
        out.append(line)
    return _join_head(out), True


def rewrite_response(head: bytes, legacy: bool) -> bytes:
    """The sdk's upgrade answer, naming ``foxglove.websocket.v1`` if the client asked for it.

    >>> ans = b"HTTP/1.1 101 Switching Protocols\\r\\nsec-websocket-protocol: foxglove.sdk.v1\\r\\n\\r\\n"
    >>> rewrite_response(ans, True).split(b"\\r\\n")[1]
    b'sec-websocket-protocol: foxglove.websocket.v1'
    >>> rewrite_response(ans, False) == ans
    True
    """
    if not legacy:
        return head
    out = []
    for line in _split_head(head):
        name, sep, value = line.partition(b":")
        if sep and name.strip().lower() == _HEADER and value.strip() == SDK_SUBPROTOCOL.encode():
            line = name + b": " + LEGACY_SUBPROTOCOL.encode()
        out.append(line)
    return _join_head(out)


async def _pipe(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
    """Copy bytes until end of file; ``drain`` makes a slow reader slow only this pipe."""
    try:
        while data := await reader.read(_CHUNK):
            writer.write(data)
            await writer.drain()
    except (ConnectionError, OSError):
        pass
    finally:
        writer.close()


class Connection:
    """One client's connection through the proxy, as its handler sees it.

    :meth:`send_text` may be called from any thread; the text goes to the client as one
    message, between two of the sdk's, after everything the sdk sent before it.
    """

    def __init__(self, loop: asyncio.AbstractEventLoop, number: int):
        self.number = number
        self._loop = loop
        self._writer: asyncio.StreamWriter | None = None
        self._bounds = Boundaries()
        self._pending: list[bytes] = []
        self.closed = False
        self.refusing = False  # refuse() owns the client's socket: the relay leaves it open
        self.subscriptions = Subscriptions()

    def __repr__(self) -> str:
        return f"<client connection {self.number}>"

    def send_text(self, text: str) -> None:
        if not self.closed:
            try:
                self._loop.call_soon_threadsafe(self._inject, text_frame(text))
            except RuntimeError:  # the loop is closed: the bridge is stopping
                pass

    def _inject(self, frame: bytes) -> None:
        if self.closed or self._bounds.closed or self._writer is None:
            return
        if self._bounds.at_boundary and not self._pending:
            self._writer.write(frame)
        else:
            self._pending.append(frame)

    async def relay_from_server(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        """The sdk's frames to the client, with :meth:`send_text`'s between whole messages."""
        self._writer = writer
        bounds = self._bounds
        try:
            while not self.closed and (data := await reader.read(_CHUNK)):
                at = bounds.feed(data)
                if self._pending and at is not None:
                    writer.write(data[:at])
                    writer.writelines(self._pending)
                    self._pending.clear()
                    writer.write(data[at:])
                else:
                    writer.write(data)
                await writer.drain()
        except (ConnectionError, OSError):
            pass
        finally:
            self.closed = True
            if not self.refusing:
                writer.close()

    async def relay_from_client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter, keep) -> None:
        """The client's frames to the sdk, but for the messages ``keep(self, payload)`` takes."""
        messages = ClientMessages(MAX_CLIENT_MESSAGE)

        def take(payload: bytes) -> bool:
            why = self.subscriptions.refusal(payload)
            if why is not None:
                print(f"foxglove: client {self.number}: {why}", file=sys.stderr, flush=True)
                send_status(self, why, 2)
                return True  # dropped: the sdk never sees it
            if keep is None:
                return False
            try:
                return keep(self, payload)
            except Exception as err:  # a handler's bug must not end the connection: the sdk gets it
                print(f"foxglove: a client message was not handled: {err!r}", file=sys.stderr, flush=True)
                return False

        try:
            while data := await reader.read(_CHUNK):
                out = messages.feed(data, take)
                if out:
                    writer.write(out)
                    await writer.drain()
        except MessageTooBig as err:
            print(f"foxglove: client {self.number} closed: {err}", file=sys.stderr, flush=True)
            writer.close()  # the sdk's end of this client, first: nothing more is relayed either way
            await self.refuse(reader, 1009, f"message too big: {err.size} bytes or more, at most {err.limit}")
        except (ConnectionError, OSError):
            pass
        finally:
            writer.close()

    async def refuse(self, reader: asyncio.StreamReader, code: int, reason: str) -> None:
        """End the connection: a close frame with ``code`` and ``reason`` (if it can go between
        two of the sdk's messages), then what the client still sends read and dropped for up to
        :data:`CLOSE_WAIT_S` (closing a socket with unread data resets it, and the client
        might never read the close frame), then the socket."""
        self.refusing = self.closed = True
        client = self._writer
        if client is None:
            return
        try:
            if self._bounds.at_boundary and not self._bounds.closed:
                client.write(close_frame(code, reason))
                await client.drain()

            async def drop():
                while await reader.read(_CHUNK):
                    pass
            await asyncio.wait_for(drop(), CLOSE_WAIT_S)
        except (asyncio.TimeoutError, ConnectionError, OSError):
            pass
        finally:
            client.close()


class SubprotocolProxy:
    """The public listening socket in front of the sdk's server (its own thread and loop).

    Parameters
    ----------
    host, port : str, int
        Where clients connect (``port`` 0: any free port; :attr:`port` tells which).
    upstream_port : int
        The sdk server's port on 127.0.0.1.
    handler : object, optional
        Takes the client messages it answers itself: ``opened(conn)`` and ``closed(conn)``
        for each :class:`Connection`, and ``offer(conn, payload) -> bool`` for each text
        message (on the proxy's thread: it must not wait for anything).
    """

    def __init__(self, host: str, port: int, upstream_port: int, handler=None, origins: OriginPolicy | None = None):
        self.host, self.port, self.upstream_port = host, port, upstream_port
        self.handler = handler
        self.origins = origins or OriginPolicy()
        self.connections = 0  # clients that completed a handshake (for the log)
        self.refused = {403: 0, 503: 0}  # upgrade requests refused, by HTTP status
        self._loop = asyncio.new_event_loop()
        self._server = None
        self._tasks: set = set()  # one per open connection
        self._thread = threading.Thread(target=self._loop.run_forever, name="foxglove-proxy", daemon=True)

    def start(self) -> int:
        """Bind and start relaying; returns the bound port. Raises ``OSError`` if the port is taken."""
        self._server = self._loop.run_until_complete(
            asyncio.start_server(self._handle, self.host, self.port, limit=MAX_HEAD))
        self.port = self._server.sockets[0].getsockname()[1]
        self._thread.start()
        return self.port

    def stop(self) -> None:
        """Close the listening socket and every open connection, then stop the loop."""
        if self._server is None or not self._thread.is_alive():
            return
        try:
            asyncio.run_coroutine_threadsafe(self._shutdown(), self._loop).result(timeout=2.0)
        except Exception:  # a connection that would not close: the process ends anyway
            pass
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=2.0)

    async def _shutdown(self) -> None:
        self._server.close()
        for task in list(self._tasks):
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)

    def _refusal(self, head: bytes) -> tuple[int, str] | None:
        """``(HTTP status, one line)`` refusing this upgrade request, or None to let it through."""
        single, origin = origin_of(head)
        if not single:
            return 403, "refused a connection with more than one Origin header"
        if not self.origins.allows(origin):
            return 403, (f"refused a connection from Origin {origin[:200]!r}: not allowed (allowed: no Origin, "
                         f"{', '.join(sorted(self.origins.allowed))}; add one with --foxglove-allow-origin)")
        if len(self._tasks) > MAX_CONNECTIONS:  # this one counted too
            return 503, f"refused a connection: {MAX_CONNECTIONS} connections are open (at most {MAX_CONNECTIONS})"
        return None

    async def _handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        up_writer = None
        self._tasks.add(asyncio.current_task())
        try:
            head = await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), HANDSHAKE_TIMEOUT_S)
            why = self._refusal(head)
            if why is not None:
                status, text = why
                self.refused[status] += 1
                print(f"foxglove: {text}", file=sys.stderr, flush=True)
                writer.write(http_refusal(status, "Forbidden" if status == 403 else "Service Unavailable", text))
                await writer.drain()
                return
            head, legacy = rewrite_request(head)
            up_reader, up_writer = await asyncio.open_connection("127.0.0.1", self.upstream_port, limit=MAX_HEAD)
            up_writer.write(head)
            answer = await asyncio.wait_for(up_reader.readuntil(b"\r\n\r\n"), HANDSHAKE_TIMEOUT_S)
            writer.write(rewrite_response(answer, legacy))
            await writer.drain()
            if answer.split(b"\r\n", 1)[0].split(b" ")[1:2] != [b"101"]:
                await asyncio.gather(_pipe(reader, up_writer), _pipe(up_reader, writer))
                return
            self.connections += 1
            conn = Connection(self._loop, self.connections)
            handler = self.handler
            if handler is not None:
                handler.opened(conn)
            try:
                await asyncio.gather(conn.relay_from_client(reader, up_writer, handler and handler.offer),
                                     conn.relay_from_server(up_reader, writer))
            finally:
                conn.closed = True
                if handler is not None:
                    handler.closed(conn)
        except (asyncio.IncompleteReadError, asyncio.LimitOverrunError, asyncio.TimeoutError,
                ConnectionError, OSError):
            pass  # a client that went away or spoke no HTTP: only its own connection ends
        except asyncio.CancelledError:
            pass  # stop(): the bridge is stopping
        finally:
            self._tasks.discard(asyncio.current_task())
            writer.close()
            if up_writer is not None:
                up_writer.close()
