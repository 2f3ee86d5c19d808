"""A Foxglove client that subscribes to every channel, for benchmarking the bridge.

``python -m benchmarks.foxglove_client [--url ws://127.0.0.1:8765] [--duration S]``

Connects (subprotocol ``foxglove.sdk.v1``, or ``--legacy`` for ``foxglove.websocket.v1``),
subscribes to each channel as it is advertised, counts the messages and bytes it receives
per topic, and prints them when ``--duration`` has passed or on Ctrl-C. With
``--stall S`` it reads nothing for ``S`` seconds after its first subscription (a client that stalls).
Run it beside ``python -m dualarm_ros.bench`` on the graph's ROS_DOMAIN_ID, with
``python -m dualarm_ros.foxglove`` serving the graph, to measure what one client costs.
"""

from __future__ import annotations

import asyncio
import json
import struct
import sys
import time

from dualarm_sim.cli import add_duration, command, parser


async def run(url: str, subprotocol: str, duration: float, stall: float) -> dict:
    """Counts ``{topic: [messages, bytes]}`` received within ``duration`` seconds."""
    import websockets

    counts: dict[str, list[int]] = {}
    topic_of_sub: dict[int, str] = {}
    end = time.monotonic() + duration
    async with websockets.connect(url, subprotocols=[subprotocol], max_size=None, open_timeout=30,
                                  ping_interval=None) as ws:
        next_id = 0
        while (left := end - time.monotonic()) > 0:
            try:
                msg = await asyncio.wait_for(ws.recv(), left)
            except (asyncio.TimeoutError, websockets.ConnectionClosed):
                break  # the time is up, or the bridge stopped (the graph's run ended)
            if isinstance(msg, bytes):
                topic = topic_of_sub.get(struct.unpack_from("<I", msg, 1)[0], "?")
                c = counts.setdefault(topic, [0, 0])
                c[0] += 1
                c[1] += len(msg)
                continue
            op = json.loads(msg)
            if op.get("op") == "advertise":
                subs = []
                for ch in op["channels"]:
                    topic_of_sub[next_id] = ch["topic"]
                    subs.append({"id": next_id, "channelId": ch["id"]})
                    next_id += 1
                await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                if stall:  # subscribed: now read nothing for a while
                    await asyncio.sleep(stall)
                    stall = 0.0
    return counts


@command
def main(argv=None) -> int:
    ap = parser("python -m benchmarks.foxglove_client", __doc__.split("\n")[0],
                ["python -m benchmarks.foxglove_client --duration 20",
                 "python -m benchmarks.foxglove_client --legacy --stall 10"])
    ap.add_argument("--url", default="ws://127.0.0.1:8765", help="the bridge's address")
    add_duration(ap, 20.0, "seconds to stay connected")
    ap.add_argument("--stall", type=float, default=0.0, help="seconds to read nothing after connecting")
    ap.add_argument("--legacy", action="store_true", help="offer foxglove.websocket.v1 instead of foxglove.sdk.v1")
    args = ap.parse_args(argv)
    proto = "foxglove.websocket.v1" if args.legacy else "foxglove.sdk.v1"
    t0 = time.monotonic()
    try:
        counts = asyncio.run(run(args.url, proto, args.duration, args.stall))
    except KeyboardInterrupt:
        return 130
    except OSError as err:
        print(f"foxglove_client: cannot connect to {args.url}: {err}", file=sys.stderr)
        return 2
    wall = time.monotonic() - t0
    for topic, (n, size) in sorted(counts.items()):
        print(f"{topic:32s} {n:8d} messages {n / wall:8.1f}/s {size / 2**20:8.2f} MiB")
    print(f"foxglove_client: {sum(c[0] for c in counts.values())} messages in {wall:.1f} s, CPU "
          f"{time.process_time():.2f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
