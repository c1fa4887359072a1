#!/usr/bin/env python3
"""CDR reference: Eclipse Cyclone DDS's serializer (Python ``cyclonedds``) for the ROS 2 types.

The Cyclone IDL types are *generated here*, not written by hand: each ``.msg`` is parsed with ROS 2
Jazzy's own ``rosidl_adapter`` -- the standard messages from the Jazzy packages installed in this
venv (``share/<pkg>/msg/*.msg``, exactly what a ROS install ships), the project's from
``acrobot_msgs/msg/`` -- and turned into ``IdlStruct`` classes named ``pkg::msg::dds_::Type_`` (what
rmw_cyclonedds_cpp registers), final extensibility, serialized as XCDR1 little-endian with the
4-byte encapsulation header: the bytes ROS 2 Jazzy over Cyclone puts on the wire. So field order and
types come from rosidl, independently of our Rust structs.

stdin: ``{"cases": [{"type": "sensor_msgs/msg/JointState", "value": {...}, "rust_hex": "..."?}]}``
stdout: ``{"cases": [{"type", "hex": <Cyclone's bytes>, "decoded": <Cyclone's decode of rust_hex>,
"fields": [[name, msg type], ...]}], "cyclonedds_version": ...}``
"""
import dataclasses
import importlib.metadata
import json
import pathlib
import sys

import cyclonedds.idl.annotations as annotate
from cyclonedds.idl import make_idl_struct
from cyclonedds.idl._support import Endianness
from cyclonedds.idl.types import float32, float64, int8, int16, int32, int64, sequence, uint8, uint16, uint32, uint64
from rosidl_adapter.parser import parse_message_string

ROOT = pathlib.Path(__file__).resolve().parent.parent
PRIMITIVES = {
    "bool": bool, "byte": uint8, "char": uint8, "int8": int8, "uint8": uint8, "int16": int16, "uint16": uint16,
    "int32": int32, "uint32": uint32, "int64": int64, "uint64": uint64, "float32": float32, "float64": float64,
    "string": str,
}


def msg_path(pkg, name):
    if pkg == "acrobot_msgs":
        return ROOT / "acrobot_msgs" / "msg" / f"{name}.msg"
    installed = pathlib.Path(sys.prefix) / "share" / pkg / "msg" / f"{name}.msg"
    # tf2_msgs has no Jazzy wheel on PyPI: its verbatim Jazzy text from acrobot_msgs/upstream/.
    return installed if installed.exists() else ROOT / "acrobot_msgs" / "upstream" / pkg / "msg" / f"{name}.msg"


class Types:
    """rosidl spec + generated Cyclone class per `pkg/Type`, built on demand."""

    def __init__(self):
        self.specs, self.classes = {}, {}

    def get(self, pkg, name):
        key = f"{pkg}/{name}"
        if key not in self.classes:
            spec = parse_message_string(pkg, name, msg_path(pkg, name).read_text(encoding="utf-8"))
            fields = {}
            for f in spec.fields:
                t = f.type
                base = PRIMITIVES[t.type] if t.is_primitive_type() else self.get(t.pkg_name, t.type)[1]
                if t.is_array:
                    if t.array_size is not None and not t.is_upper_bound:
                        raise NotImplementedError(f"fixed arrays ({key}.{f.name})")
                    base = sequence[base] if t.array_size is None else sequence[base, t.array_size]
                fields[f.name] = base
            cls = make_idl_struct(f"{name}_", f"{pkg}::msg::dds_::{name}_", fields)
            annotate.final(cls)
            self.specs[key], self.classes[key] = spec, cls
        return self.specs[key], self.classes[key]

    def build(self, pkg, name, value):
        spec, cls = self.get(pkg, name)
        kw = {}
        for f in spec.fields:
            t, v = f.type, value[f.name]
            if t.is_primitive_type():
                conv = PRIMITIVES[t.type]
                conv = {str: str, bool: bool}.get(conv, float if t.type.startswith("float") else int)
                kw[f.name] = [conv(x) for x in v] if t.is_array else conv(v)
            else:
                sub = lambda x: self.build(t.pkg_name, t.type, x)  # noqa: E731
                kw[f.name] = [sub(x) for x in v] if t.is_array else sub(v)
        return cls(**kw)


def plain(obj):
    if dataclasses.is_dataclass(obj):
        return {f.name: plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, list):
        return [plain(x) for x in obj]
    return obj


def main():
    req = json.load(sys.stdin)
    types = Types()
    out = []
    for case in req["cases"]:
        pkg, _, name = case["type"].split("/")
        obj = types.build(pkg, name, case["value"])
        data = obj.serialize(endianness=Endianness.Little, use_version_2=False)
        spec, cls = types.get(pkg, name)
        res = {"type": case["type"], "hex": data.hex(),
               "fields": [[f.name, str(f.type)] for f in spec.fields]}
        if "rust_hex" in case:
            res["decoded"] = plain(cls.deserialize(bytes.fromhex(case["rust_hex"])))  # XCDR version from the header
        out.append(res)
    print(json.dumps({"cases": out, "cyclonedds_version": importlib.metadata.version("cyclonedds")}))


if __name__ == "__main__":
    main()
