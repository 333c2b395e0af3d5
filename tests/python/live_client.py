"""A Foxglove WebSocket client (the `websockets` package, no Foxglove code): connect to a
`beamtwin ... --live` server, check serverInfo and the channel advertisements, subscribe to
/daq/sample, /daq/command and /twin/scene, decode every message until the server closes, print a JSON
summary. Optional T:NAME:VALUE arguments (VALUE a number, true/false, or s=TEXT for a string;
NAME `FLOOD` sends VALUE hostile sets at once, `SUBSCRIBE`/`GET` with s=A,B subscribe to or get
those parameters) set a parameter once a sample at or after T s arrives
(the Foxglove `setParameters` operation); the server's `parameterValues` answers are kept.
Usage: live_client.py PORT [TIMEOUT_S [T:NAME:VALUE ...]]"""
import asyncio
import json
import struct
import sys

import websockets


async def main(port, timeout_s, sets):
    out = {"server_info": None, "channels": {}, "samples": [], "scene": 0, "scene_bytes": 0,
           "capabilities": [], "parameter_values": [], "pushed": [], "sent": [],
           "commands": [], "type_unions": []}
    async with websockets.connect(
        f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], max_size=None
    ) as ws:
        subscribed = {}
        async def reader():
            async for msg in ws:
                if isinstance(msg, str):
                    m = json.loads(msg)
                    if m["op"] == "serverInfo":
                        out["server_info"] = m.get("name")
                        out["capabilities"] = m.get("capabilities", [])
                    elif m["op"] == "parameterValues":
                        if "id" in m:
                            out["parameter_values"].append(m["parameters"])
                        else:
                            out["pushed"].append(m["parameters"])
                    elif m["op"] == "advertise":
                        subs = []
                        for c in m["channels"]:
                            out["channels"][c["topic"]] = {
                                "encoding": c["encoding"],
                                "schemaName": c["schemaName"],
                                "schemaEncoding": c.get("schemaEncoding"),
                            }
                            if c.get("schemaEncoding") == "jsonschema" and has_union(
                                    json.loads(c["schema"])):
                                out["type_unions"].append(c["topic"])
                            if c["topic"] in ("/daq/sample", "/twin/scene", "/daq/command"):
                                sid = len(subscribed) + 1
                                subscribed[sid] = c["topic"]
                                subs.append({"id": sid, "channelId": c["id"]})
                        if subs:
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                else:
                    if msg[0] != 1:
                        continue
                    sid, _ts = struct.unpack_from("<IQ", msg, 1)
                    payload = msg[13:]
                    if subscribed.get(sid) == "/daq/sample":
                        t = json.loads(payload)["t_s"]
                        out["samples"].append(t)
                        while sets and t >= sets[0][0]:
                            at, name, value = sets.pop(0)
                            if name == "SUBSCRIBE":
                                await ws.send(json.dumps({"op": "subscribeParameterUpdates",
                                    "parameterNames": value.split(",")}))
                            elif name == "GET":
                                await ws.send(json.dumps({"op": "getParameters", "id": "get",
                                    "parameterNames": value.split(",")}))
                            elif name == "FLOOD":
                                # A hostile viewer: VALUE sets of 30 kB names with control
                                # characters in them, as fast as it can send them.
                                for i in range(int(value)):
                                    bad = f"\x1b[2J{i}" + "n" * 30000
                                    await ws.send(json.dumps({"op": "setParameters",
                                        "parameters": [{"name": bad, "value": 1.0}]}))
                            else:
                                await ws.send(json.dumps({"op": "setParameters", "id": name,
                                    "parameters": [{"name": name, "value": value}]}))
                            out["sent"].append([t, name, value])
                    elif subscribed.get(sid) == "/daq/command":
                        c = json.loads(payload)
                        out["commands"].append([c["t_s"], c.get("amp_v")])
                    elif subscribed.get(sid) == "/twin/scene":
                        out["scene"] += 1
                        out["scene_bytes"] = max(out["scene_bytes"], len(payload))
        try:
            await asyncio.wait_for(reader(), timeout_s)
        except (asyncio.TimeoutError, websockets.ConnectionClosed):
            pass
    t = out.pop("samples")
    out["sample_count"] = len(t)
    out["in_order"] = all(b > a for a, b in zip(t, t[1:]))
    out["first_t_s"] = t[0] if t else None
    out["last_t_s"] = t[-1] if t else None
    print(json.dumps(out))


def has_union(v):
    """A `type` list or a null alternative anywhere: what the JSON-schema parser of Foxglove
    Studio 1.x and Lichtblick rejects (the channel becomes unusable)."""
    if isinstance(v, dict):
        if isinstance(v.get("type"), list):
            return True
        for k in ("anyOf", "oneOf"):
            if any(isinstance(x, dict) and x.get("type") == "null" for x in v.get(k, [])):
                return True
        return any(has_union(x) for x in v.values())
    if isinstance(v, list):
        return any(has_union(x) for x in v)
    return False


def parse_set(a):
    t, name, value = a.split(":", 2)
    if value.startswith("s="):
        return (float(t), name, value[2:])
    return (float(t), name, value == "true" if value in ("true", "false") else float(value))


asyncio.run(main(int(sys.argv[1]), float(sys.argv[2]) if len(sys.argv) > 2 else 60.0,
                 [parse_set(a) for a in sys.argv[3:]]))
