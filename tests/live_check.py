"""A viewer of `mill-host simulate --live`, speaking Foxglove's WebSocket
protocol (foxglove.websocket.v1, which the foxglove SDK's server negotiates
under the name foxglove.sdk.v1) with the `websockets` package
(examples/requirements-live.txt), for tests/tests/live.rs.

It subscribes to every advertised channel, receives the binary messageData
frames until they span --before seconds of simulated time (their own
timestamps: however late the run starts), reads the gain parameter, sends refused
setParameters (an unknown name, a value out of range, a string, a NaN),
sets --gain and waits for its parameterValues reply and the status naming
the tick it was applied from, receives --after seconds of simulated time more and prints
one JSON document on stdout: each topic's messages (log time in ns and
each field decoded from ROS 2 CDR: an f64 as its 64 bits, an integer as
it is), the replies and the status messages.
"""

import argparse
import asyncio
import json
import struct
import sys
import time

import websockets

# Longest wait for any one step, wall-clock s (a step ends on what it waits for).
WALL_LIMIT = 30.0
SIZES = {"float64": ("<d", 8), "uint16": ("<H", 2), "uint32": ("<I", 4), "bool": ("<?", 1)}


def fields(schema):
    """(type, name) of each field of a ros2msg schema text."""
    out = []
    for line in schema.splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            kind, name = line.split()[:2]
            out.append((kind, name))
    return out


def decode(data, spec):
    """A CDR little-endian message: each field aligned to its size after the 4-byte header."""
    body, at, out = data[4:], 0, {}
    for kind, name in spec:
        fmt, size = SIZES[kind]
        at = (at + size - 1) // size * size
        (v,) = struct.unpack_from(fmt, body, at)
        at += size
        out[name] = struct.unpack("<Q", struct.pack("<d", v))[0] if kind == "float64" else int(v)
    return out


async def main(a):
    doc = {"messages": {}, "replies": [], "statuses": [], "advertised": []}
    async with websockets.connect(a.url, subprotocols=["foxglove.sdk.v1"], max_size=None) as ws:
        channels, subs = {}, {}

        async def receive(seconds, until=None):
            """Frames for `seconds` (or until `until(frame)` is true); False if the server closed."""
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                try:
                    frame = await asyncio.wait_for(ws.recv(), max(0.0, end - time.monotonic()))
                except asyncio.TimeoutError:
                    return True
                except websockets.ConnectionClosed:
                    return False
                if isinstance(frame, bytes):
                    if frame[0] == 1:
                        sub, t = struct.unpack_from("<IQ", frame, 1)
                        topic, spec, _ = subs[sub]
                        doc["messages"].setdefault(topic, []).append([t, decode(frame[13:], spec)])
                    if until is not None and until({}):
                        return True
                    continue
                msg = json.loads(frame)
                op = msg.get("op")
                if op == "advertise":
                    for c in msg["channels"]:
                        channels[c["id"]] = c
                        doc["advertised"].append({k: c[k] for k in ("topic", "encoding", "schemaName", "schemaEncoding")})
                    taken = {s[2] for s in subs.values()}
                    fresh = [cid for cid in sorted(channels) if cid not in taken]
                    new = [{"id": len(subs) + i, "channelId": cid} for i, cid in enumerate(fresh)]
                    for s in new:
                        c = channels[s["channelId"]]
                        subs[s["id"]] = (c["topic"], fields(c["schema"]), s["channelId"])
                    if new:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                elif op == "parameterValues":
                    doc["replies"].append(msg)
                elif op == "status":
                    doc["statuses"].append(msg)
                if until is not None and until(msg):
                    return True
            return True

        def spanned(seconds):
            """True once the /plant messages from now on span `seconds` of simulated time."""
            start = len(doc["messages"].get("/plant", []))

            def done(_msg):
                got = doc["messages"].get("/plant", [])[start:]
                return len(got) > 1 and got[-1][0] - got[0][0] >= seconds * 1e9

            return done

        open_ = await receive(WALL_LIMIT, spanned(a.before))
        if open_:
            await ws.send(json.dumps({"op": "getParameters", "parameterNames": [], "id": "get"}))
            open_ = await receive(5.0, lambda m: m.get("id") == "get")
        bad = [
            '{"op":"setParameters","parameters":[{"name":"no.such.key","value":1.0}],"id":"unknown"}',
            '{"op":"setParameters","parameters":[{"name":"%s","value":1e300}],"id":"range"}' % a.name,
            '{"op":"setParameters","parameters":[{"name":"%s","value":"fast"}],"id":"string"}' % a.name,
            '{"op":"setParameters","parameters":[{"name":"%s","value":NaN}],"id":"nan"}' % a.name,
        ]
        for text in bad:
            if open_:
                await ws.send(text)
                open_ = await receive(5.0, lambda m: m.get("op") == "status")
        if open_:
            await ws.send(json.dumps({"op": "setParameters", "parameters": [{"name": a.name, "value": a.gain}], "id": "set"}))
            applied = lambda m: m.get("op") == "status" and "applied from tick" in m.get("message", "")
            seen = {"reply": False, "status": False}

            def both(m):
                seen["reply"] |= m.get("id") == "set"
                seen["status"] |= applied(m)
                return seen["reply"] and seen["status"]

            open_ = await receive(10.0, both)
        if open_:
            await receive(WALL_LIMIT, spanned(a.after))
    json.dump(doc, sys.stdout)


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--url", required=True)
    p.add_argument("--name", required=True, help="the gain parameter's name")
    p.add_argument("--gain", type=float, required=True)
    p.add_argument("--before", type=float, default=1.0, help="simulated seconds to receive first")
    p.add_argument("--after", type=float, default=0.5, help="simulated seconds to receive after the gain")
    asyncio.run(main(p.parse_args()))
