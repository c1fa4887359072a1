#!/usr/bin/env python3
"""Definition reference: parse our complete ``ros2msg`` definitions with the two independent readers
a bag user has -- ``mcap_ros2`` (mcap-ros2-support, what ``read_ros2_messages`` uses) and
``rosbags`` (``get_types_from_msg``, what ``AnyReader`` uses for MCAP schemas) -- and decode
messages we serialized with decoders built *only* from those definition texts.

stdin: ``{"cases": [{"type": "pkg/msg/Type", "definition": "...", "hex": "<our CDR>",
"value": {...}}]}``
stdout: ``{"cases": [{"type", "rosbags_types": [...], "rosbags": <decoded>, "rosbags_constants": {...},
"mcap_ros2": <decoded>,
"mcap_ros2_hex": <mcap_ros2's encoding of value>}], "versions": {...}}``
"""
import dataclasses
import importlib.metadata
import json
import sys

from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic
from rosbags.typesys import Stores, get_types_from_msg, get_typestore


def plain(obj):
    """Decoded message -> JSON-able value (both readers' object kinds, numpy arrays)."""
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, (list, tuple)):
        return [plain(x) for x in obj]
    if dataclasses.is_dataclass(obj):
        # rosbags puts .msg constants (UPPER_CASE) and __msgtype__ among the fields: not data.
        return {f.name: plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                if not f.name.startswith("__") and not f.name.isupper()}
    slots = getattr(obj, "__slots__", None)
    if slots:
        return {s: plain(getattr(obj, s)) for s in slots}
    return obj


def main():
    req = json.load(sys.stdin)
    out = []
    for case in req["cases"]:
        name, text = case["type"], case["definition"]
        data = bytes.fromhex(case["hex"])
        res = {"type": name}

        types = get_types_from_msg(text, name)
        store = get_typestore(Stores.EMPTY)
        store.register(types)
        res["rosbags_types"] = sorted(types)
        msg = store.deserialize_cdr(data, name)
        res["rosbags"] = plain(msg)
        res["rosbags_constants"] = {f.name: getattr(msg, f.name) for f in dataclasses.fields(msg) if f.name.isupper()}

        decoders = generate_dynamic(name, text)
        res["mcap_ros2"] = plain(decoders[name](data))
        encoders = serialize_dynamic(name, text)
        res["mcap_ros2_hex"] = bytes(encoders[name](case["value"])).hex()
        out.append(res)
    versions = {p: importlib.metadata.version(p) for p in ("mcap-ros2-support", "rosbags")}
    print(json.dumps({"cases": out, "versions": versions}))


if __name__ == "__main__":
    main()
