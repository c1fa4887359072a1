#!/usr/bin/env python3
"""RIHS01 type hashes (REP-2011) of our message types, computed three independent ways.

* ``rosbags``: the ``.msg`` texts (Jazzy's installed files for the standard types, ``acrobot_msgs/msg/``
  for ours) registered in an empty ``Typestore`` with ``get_types_from_msg``, then
  ``Typestore.hash_rihs01`` (rosbags' own implementation of the hash);
* ``rosidl``: ROS 2's generator itself -- the IDL (Jazzy's installed ``share/<pkg>/msg/<Type>.idl``;
  for ours ``rosidl_adapter`` converts the ``.msg`` to IDL), parsed by ``rosidl_parser``, described by
  ``rosidl_generator_type_description`` and hashed by its ``calculate_type_hash``; also the exact
  JSON text that function hashes, for diagnosing a mismatch;
* ``jazzy``: for the standard types, the hash the Jazzy interface packages ship in
  ``share/<pkg>/msg/<Type>.json`` (``type_hashes[0]``; built by colcon on the ROS build farm);
* ``rosbags_jazzy``: the hash of the type in rosbags' bundled ROS 2 Jazzy typestore
  (``Stores.ROS2_JAZZY``, rosbags' own copy of the Jazzy definitions), for the standard types.

``tf2_msgs`` has no interface wheel on PyPI: its ``.msg`` text is taken from ``acrobot_msgs/upstream/``
(``installed: false``), and its independent check is ``rosbags_jazzy``.

stdin: ``{"types": ["std_msgs/msg/Header", "acrobot_msgs/msg/HybridStatus", ...]}``
stdout: ``{"types": {name: {"rosbags", "rosidl", "rosidl_json", "jazzy"|null, "jazzy_all": {..}}},
"versions": {...}}``
"""
import contextlib
import copy
import hashlib
import importlib.metadata
import io
import json
import pathlib
import sys
import tempfile

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.interfaces import Nodetype
from rosidl_adapter.msg import convert_msg_to_idl
from rosidl_generator_type_description import (
    calculate_type_hash,
    extract_full_type_description,
    serialize_individual_type_description,
)
from rosidl_parser.definition import IdlLocator, Message
from rosidl_parser.parser import parse_idl_file

ROOT = pathlib.Path(__file__).resolve().parent.parent
SHARE = pathlib.Path(sys.prefix) / "share"
OWN = "acrobot_msgs"


def msg_path(pkg, name):
    if pkg == OWN:
        return ROOT / OWN / "msg" / f"{name}.msg"
    installed = SHARE / pkg / "msg" / f"{name}.msg"
    return installed if installed.exists() else ROOT / OWN / "upstream" / pkg / "msg" / f"{name}.msg"


def installed(pkg):
    return (SHARE / pkg / "msg").is_dir()


def closure(names):
    """Every type the requested ones reference (by rosbags' parse), so both sides see all texts."""
    todo, seen = list(names), {}
    while todo:
        full = todo.pop()
        if full in seen:
            continue
        pkg, _, name = full.split("/")
        text = msg_path(pkg, name).read_text(encoding="utf-8")
        seen[full] = text
        types = get_types_from_msg(text, full)
        for _, desc in types[full][1]:
            todo.extend(nested_names(desc))
    return seen


def nested_names(desc):
    kind, rest = desc
    if kind == Nodetype.NAME:
        return [rest]
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        (sub_kind, sub), _ = rest
        return [sub] if sub_kind == Nodetype.NAME else []
    return []


def rosbags_hashes(texts):
    store = get_typestore(Stores.EMPTY)
    for full, text in texts.items():
        store.register(get_types_from_msg(text, full))
    return {full: store.hash_rihs01(full) for full in texts}


def idl_message(pkg, name, tmp):
    if not installed(pkg) and pkg != OWN:
        with contextlib.redirect_stdout(io.StringIO()):
            base = ROOT / OWN / "upstream" / pkg
            idl = convert_msg_to_idl(base, pkg, pathlib.Path("msg") / f"{name}.msg", pathlib.Path(tmp))
        locator = IdlLocator(pathlib.Path(tmp), idl.name)
    elif pkg == OWN:
        with contextlib.redirect_stdout(io.StringIO()):
            idl = convert_msg_to_idl(ROOT / OWN, OWN, pathlib.Path("msg") / f"{name}.msg", pathlib.Path(tmp))
        locator = IdlLocator(pathlib.Path(tmp), idl.name)
    else:
        locator = IdlLocator(SHARE / pkg, pathlib.Path("msg") / f"{name}.idl")
    (msg,) = parse_idl_file(locator).content.get_elements_of_type(Message)
    return msg


def rosidl_hashes(texts):
    type_map = {}
    with tempfile.TemporaryDirectory() as tmp:
        for full in texts:
            pkg, _, name = full.split("/")
            msg = idl_message(pkg, name, tmp)
            type_map[full] = serialize_individual_type_description(msg.structure.namespaced_type, msg.structure.members)
    out = {}
    for full in texts:
        desc = extract_full_type_description(full, type_map)
        hashable = copy.deepcopy(desc)
        for td in [hashable["type_description"], *hashable["referenced_type_descriptions"]]:
            for f in td["fields"]:
                del f["default_value"]
        text = json.dumps(hashable, ensure_ascii=True, separators=(", ", ": "), sort_keys=False)
        h = calculate_type_hash(desc)
        assert h == "RIHS01_" + hashlib.sha256(text.encode()).hexdigest(), "JSON reproduction differs from rosidl"
        out[full] = (h, text)
    return out


def jazzy_hashes(full):
    pkg, _, name = full.split("/")
    if pkg == OWN:
        return None, {}
    path = SHARE / pkg / "msg" / f"{name}.json"
    if not path.exists():
        return None, {}
    data = json.loads(path.read_text(encoding="utf-8"))
    hashes = {h["type_name"]: h["hash_string"] for h in data.get("type_hashes", [])}
    return hashes.get(full), hashes


def main():
    req = json.load(sys.stdin)
    texts = closure(req["types"])
    rb = rosbags_hashes(texts)
    ri = rosidl_hashes(texts)
    jazzy_store = get_typestore(Stores.ROS2_JAZZY)
    out = {}
    for full in req["types"]:
        jazzy, jazzy_all = jazzy_hashes(full)
        pkg = full.split("/")[0]
        bundled = jazzy_store.hash_rihs01(full) if pkg != OWN and full in jazzy_store.fielddefs else None
        out[full] = {"rosbags": rb[full], "rosidl": ri[full][0], "rosidl_json": ri[full][1],
                     "jazzy": jazzy, "jazzy_all": jazzy_all, "rosbags_jazzy": bundled,
                     "installed": pkg == OWN or installed(pkg)}
    versions = {p: importlib.metadata.version(p) for p in ("rosbags", "ros-rosidl-generator-type-description",
                                                           "ros-std-msgs", "ros-sensor-msgs")}
    print(json.dumps({"types": out, "versions": versions}))


if __name__ == "__main__":
    main()
