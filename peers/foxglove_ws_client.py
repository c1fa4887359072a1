#!/usr/bin/env python3
"""Foxglove WebSocket client (Python ``websockets``): what Foxglove does when it opens a live connection.

usage: foxglove_ws_client.py PORT TIMEOUT_S

Connects to ``ws://127.0.0.1:PORT`` (retrying until the server is up, at most TIMEOUT_S in all) with
the subprotocol ``foxglove.sdk.v1`` (the Foxglove WebSocket protocol, JSON control messages and
binary data messages), reads ``serverInfo`` and ``advertise``, subscribes to every advertised
channel, and takes the first binary ``MessageData`` frame (opcode 0x01: ``u32`` subscription id,
``u64`` log time [ns], payload, little endian) of each channel. Each payload is decoded with
rosbags' ``deserialize_cdr``, twice where it can be: with types built only from the channel's
advertised ``ros2msg`` schema (``get_types_from_msg`` on the schema text), and with rosbags'
bundled ROS 2 Jazzy typestore (independent of anything the server sent).

stdout: ``{"server_info": {...}, "subprotocol", "channels": [...], "messages": {topic: decoded},
"jazzy": {topic: decoded}, "log_time_ns": {topic: int}, "missing": [topics without a message],
"versions": {...}}``
"""
import asyncio
import dataclasses
import importlib.metadata
import json
import struct
import sys
import time

import websockets
from rosbags.typesys import Stores, get_types_from_msg, get_typestore


def plain(obj):
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, (list, tuple)):
        return [plain(x) for x in obj]
    if dataclasses.is_dataclass(obj):
        return {f.name: plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                if not f.name.startswith("__") and not f.name.isupper()}
    return obj


def decode(store, raw, typename):
    return plain(store.deserialize_cdr(raw, typename))


async def session(port, deadline):
    url = f"ws://127.0.0.1:{port}"
    last_err = None
    while time.monotonic() < deadline:
        try:
            ws = await websockets.connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None, open_timeout=2)
            break
        except (OSError, websockets.exceptions.InvalidHandshake, asyncio.TimeoutError) as e:
            last_err = e
            await asyncio.sleep(0.05)
    else:
        raise SystemExit(f"no Foxglove server on {url} before the deadline: {last_err!r}")
    out = {"subprotocol": ws.subprotocol, "channels": [], "raw": {}, "log_time_ns": {}}
    by_sub = {}
    async with ws:
        while time.monotonic() < deadline:
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=max(0.01, deadline - time.monotonic()))
            except asyncio.TimeoutError:
                break
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "serverInfo":
                    out["server_info"] = msg
                elif msg.get("op") == "advertise":
                    subs = []
                    for ch in msg["channels"]:
                        out["channels"].append(ch)
                        sub_id = len(by_sub) + 1
                        by_sub[sub_id] = ch
                        subs.append({"id": sub_id, "channelId": ch["id"]})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            elif frame and frame[0] == 0x01:
                sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
                ch = by_sub.get(sub_id)
                if ch is not None and ch["topic"] not in out["raw"]:
                    out["raw"][ch["topic"]] = (ch, bytes(frame[13:]))
                    out["log_time_ns"][ch["topic"]] = log_time
            if by_sub and len(out["raw"]) == len(by_sub):
                break
    return out


def main():
    port, timeout = int(sys.argv[1]), float(sys.argv[2])
    got = asyncio.run(session(port, time.monotonic() + timeout))
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    messages, from_jazzy = {}, {}
    for topic, (ch, raw) in got.pop("raw").items():
        store = get_typestore(Stores.EMPTY)
        store.register(get_types_from_msg(ch["schema"], ch["schemaName"]))
        messages[topic] = decode(store, raw, ch["schemaName"])
        if ch["schemaName"] in jazzy.fielddefs:
            from_jazzy[topic] = decode(jazzy, raw, ch["schemaName"])
    topics = [c["topic"] for c in got["channels"]]
    print(json.dumps(got | {
        "messages": messages, "jazzy": from_jazzy, "missing": [t for t in topics if t not in messages],
        "versions": {p: importlib.metadata.version(p) for p in ("websockets", "rosbags")},
    }))


if __name__ == "__main__":
    main()
