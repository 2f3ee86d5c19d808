"""A client that does what Lichtblick and the Foxglove app do on connecting, window by window.

``python -m benchmarks.foxglove_app [--url ws://127.0.0.1:8765] [--windows 12] [--window 5]
[--every 15] [--topics T ...] [--set NAME=VALUE] [--json]``

It offers both subprotocol names (Lichtblick's order: ``foxglove.websocket.v1``,
``foxglove.sdk.v1``); asks for every parameter (``getParameters`` with no names, id
``get-all-params``) as soon as the server says it has the parameters capability and every
``--every`` seconds after (the app: 15 s); subscribes to ``--topics`` as they are advertised
(default: what the shipped layout shows, :func:`dualarm_ros.foxglove.layout.topics`); and
subscribes to the updates of each parameter it has not seen before
(``subscribeParameterUpdates``), where the server offers that. ``--set NAME=VALUE`` sets a
parameter once the first answer has come (as the app's parameter panel does, with a
request id).

It counts the messages of each topic in ``--windows`` windows of ``--window`` seconds, from
the moment it has subscribed to every topic; then it waits (at most ``--drain`` s) for the
answers still owed. If the bridge stops first, it reports the windows completed until then.
It prints one line per window and per request kind, or with ``--json`` one JSON object
(what ``tests/test_foxglove.py`` reads).
"""

from __future__ import annotations

import asyncio
import json
import struct
import sys
import time

from dualarm_sim.cli import parser

#: Lichtblick's order of the subprotocol names it offers (FoxgloveWebSocketPlayer).
SUBPROTOCOLS = ["foxglove.websocket.v1", "foxglove.sdk.v1"]
#: The id Lichtblick sends with every every-parameter request.
GET_ALL_ID = "get-all-params"


async def replay(url: str, topics: list[str], windows: int, window_s: float, every_s: float,
                 sets: dict, drain_s: float = 30.0, advertise_s: float = 60.0, parameters: bool = True) -> dict:
    """The run's figures: per-window message counts per topic, the requests and their answers."""
    import websockets

    out = {"windows": [], "get_all": {"sent": 0, "answered": 0, "latency_s": [], "sizes": []},
           "values": {}, "updates": {}, "set": {}, "statuses": [], "subscribed_updates": 0}
    async with websockets.connect(url, subprotocols=SUBPROTOCOLS, max_size=None, open_timeout=30,
                                  ping_interval=None) as ws:
        out["protocol"] = ws.subprotocol
        subs: dict[int, str] = {}
        seen: set[str] = set()
        caps: list[str] = []
        sent_at: list[float] = []
        set_at: dict[str, float] = {}
        pending_sets = dict(sets)
        t_windows = None
        deadline = time.monotonic() + advertise_s
        next_get = None
        counts: list[dict] = []
        types: dict[str, str] = {}

        async def send(msg: dict) -> None:
            await ws.send(json.dumps(msg))

        async def get_all() -> None:
            out["get_all"]["sent"] += 1
            sent_at.append(time.monotonic())
            await send({"op": "getParameters", "parameterNames": [], "id": GET_ALL_ID})

        while True:
            now = time.monotonic()
            if t_windows is None and now > deadline:
                raise TimeoutError(f"not every topic was advertised within {advertise_s:g} s: "
                                   f"subscribed {sorted(subs.values())} of {topics}")
            if t_windows is not None:
                w = int((now - t_windows) // window_s)
                if w >= windows:
                    owed = out["get_all"]["sent"] - out["get_all"]["answered"] + sum(
                        1 for s in out["set"].values() if s["answer"] is None)
                    if not owed or now > t_windows + windows * window_s + drain_s:
                        break
            if next_get is not None and now >= next_get and (t_windows is None or
                                                             now < t_windows + windows * window_s):
                await get_all()
                next_get += every_s
            timeout = 0.2 if next_get is None else max(min(next_get - now, 0.2), 0.01)
            try:
                msg = await asyncio.wait_for(ws.recv(), timeout)
            except asyncio.TimeoutError:
                continue
            except websockets.ConnectionClosed:  # the bridge stopped (its run_all ended)
                out["closed_early"] = True
                break
            now = time.monotonic()
            if isinstance(msg, bytes):
                if msg[0] == 1 and t_windows is not None:
                    w = int((now - t_windows) // window_s)
                    if w < windows:
                        topic = subs.get(struct.unpack_from("<I", msg, 1)[0], "?")
                        counts[w][topic] = counts[w].get(topic, 0) + 1
                continue
            op = json.loads(msg)
            kind = op.get("op")
            if kind == "serverInfo":
                caps = op.get("capabilities", [])
                out["capabilities"] = caps
                if "parameters" in caps and parameters:
                    await get_all()
                    next_get = time.monotonic() + every_s
            elif kind == "advertise":
                new = []
                for c in op["channels"]:
                    if c["topic"] in topics and c["topic"] not in subs.values():
                        subs[len(subs)] = c["topic"]
                        new.append({"id": len(subs) - 1, "channelId": c["id"]})
                if new:
                    await send({"op": "subscribe", "subscriptions": new})
                if t_windows is None and set(topics) <= set(subs.values()):
                    t_windows = time.monotonic()
                    counts = [{} for _ in range(windows)]
            elif kind == "parameterValues":
                params = op.get("parameters", [])
                rid = op.get("id")
                if rid == GET_ALL_ID:
                    a = out["get_all"]
                    if a["answered"] < len(sent_at):
                        a["latency_s"].append(round(now - sent_at[a["answered"]], 3))
                    a["answered"] += 1
                    a["sizes"].append(len(params))
                    out["values"] = {p["name"]: p.get("value") for p in params}
                    types = {p["name"]: p["type"] for p in params if "type" in p}
                elif rid in set_at:
                    name = rid.removeprefix("set-")
                    out["set"][name] = {"answer": {p["name"]: p.get("value") for p in params}.get(name),
                                        "latency_s": round(now - set_at.pop(rid), 3)}
                elif rid is None:
                    out["updates"].update({p["name"]: p.get("value") for p in params})
                new_names = [p["name"] for p in params if p["name"] not in seen]
                seen.update(new_names)
                if new_names and "parametersSubscribe" in caps:
                    out["subscribed_updates"] += len(new_names)
                    await send({"op": "subscribeParameterUpdates", "parameterNames": new_names})
                if rid == GET_ALL_ID and pending_sets:
                    for name, value in pending_sets.items():
                        set_at[f"set-{name}"] = now
                        out["set"][name] = {"answer": None, "latency_s": None}
                        param = {"name": name, "value": value}
                        if name in types:  # as the app does: the type it was sent
                            param["type"] = types[name]
                        await send({"op": "setParameters", "id": f"set-{name}", "parameters": [param]})
                    pending_sets = {}
            elif kind == "status":
                out["statuses"].append({"level": op.get("level"), "message": op.get("message")})
        done = windows
        if out.get("closed_early"):
            done = 0 if t_windows is None else min(windows, int((time.monotonic() - t_windows) // window_s))
        out["windows"] = [{t: c.get(t, 0) for t in topics} for c in counts[:done]]
    out["cpu_s"] = round(time.process_time(), 2)
    return out


def _value(text: str):
    try:
        return json.loads(text)
    except ValueError:
        return text


def main(argv=None) -> int:
    from dualarm_ros.foxglove.layout import topics as layout_topics

    ap = parser("python -m benchmarks.foxglove_app", __doc__.split("\n")[0],
                ["python -m benchmarks.foxglove_app --windows 12 --every 5",
                 "python -m benchmarks.foxglove_app --topics /viz/markers /joint_states "
                 "--set /controller.controller.K_I=6.5 --json"])
    ap.add_argument("--url", default="ws://127.0.0.1:8765", help="the bridge's address")
    ap.add_argument("--topics", nargs="*", default=layout_topics(), help="topics to subscribe to (none: no data)")
    ap.add_argument("--no-parameters", action="store_true",
                    help="send no parameter request (to tell the cost of the data from that of the parameters)")
    ap.add_argument("--windows", type=int, default=12, help="number of windows counted")
    ap.add_argument("--window", type=float, default=5.0, help="length of a window (s)")
    ap.add_argument("--every", type=float, default=15.0, help="seconds between requests for every parameter")
    ap.add_argument("--drain", type=float, default=30.0, help="seconds to wait for answers still owed")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="set a parameter once the first answer has come (repeatable)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    for name, value, lo in (("--windows", args.windows, 1), ("--window", args.window, 0.1),
                            ("--every", args.every, 0.1)):
        if not value >= lo:
            ap.error(f"{name} = {value} is out of range: at least {lo}")
    sets = {}
    for item in args.set:
        name, sep, value = item.partition("=")
        if not sep or not name:
            ap.error(f"--set {item!r}: expected NAME=VALUE, e.g. /controller.controller.K_I=6.5")
        sets[name] = _value(value)
    try:
        out = asyncio.run(replay(args.url, args.topics, args.windows, args.window, args.every, sets, args.drain,
                                 parameters=not args.no_parameters))
    except KeyboardInterrupt:
        return 130
    except (OSError, TimeoutError) as err:
        print(f"foxglove_app: {args.url}: {err}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(out), flush=True)
        return 0
    print(f"protocol {out['protocol']}, capabilities {', '.join(out.get('capabilities', []))}")
    for i, w in enumerate(out["windows"]):
        print(f"window {i + 1:2d} ({i * args.window:5.1f}-{(i + 1) * args.window:5.1f} s): "
              + "  ".join(f"{t} {n}" for t, n in w.items()))
    g = out["get_all"]
    print(f"getParameters []: {g['sent']} sent, {g['answered']} answered; parameters per answer "
          f"{g['sizes']}; seconds to answer {g['latency_s']}")
    for name, s in out["set"].items():
        print(f"setParameters {name}: answered {s['answer']!r} after {s['latency_s']} s; "
              f"update {out['updates'].get(name)!r}")
    for s in out["statuses"]:
        print(f"status (level {s['level']}): {s['message']}")
    closed = "; the bridge closed the connection" if out.get("closed_early") else ""
    print(f"foxglove_app: CPU {out['cpu_s']:.2f} s{closed}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
