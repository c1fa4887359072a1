#!/usr/bin/env python3
"""rosidl reference for acrobot_msgs' .msg files and the standard texts we embed.

* standard types: the ``.msg`` text exactly as ROS 2 Jazzy installs it (``share/<pkg>/msg/``, from
  the Jazzy interface packages in this venv -- what rosbag2 reads when it writes a schema), and its
  fields as ``rosidl_adapter`` parses them;
* ``acrobot_msgs`` types: the first steps of ``rosidl_generate_interfaces`` -- ``rosidl_adapter``
  converts ``msg/*.msg`` to IDL, ``rosidl_parser`` parses that IDL -- reporting the members,
  constants, and field names that collide with OMG IDL 4.2 keywords (case-insensitive; rosidl
  itself does not reject them, ros2/rosidl#740, but IDL tools such as Cyclone's idlc do).

stdin: ``{"types": ["sensor_msgs/msg/JointState", "acrobot_msgs/msg/HybridStatus", ...]}``
stdout: ``{"types": {name: {"text"?, "fields": [[name, type]], "constants": {..}, "idl_members"?,
"idl_keyword_collisions": [...]}}}``
"""
import contextlib
import io
import json
import pathlib
import sys
import tempfile

from rosidl_adapter.msg import convert_msg_to_idl
from rosidl_adapter.parser import parse_message_string
from rosidl_parser.definition import IdlLocator, Message
from rosidl_parser.parser import parse_idl_file

ROOT = pathlib.Path(__file__).resolve().parent.parent

# OMG IDL 4.2, section 7.2.4 (keywords), plus the ROS 2 IDL integer type names.
IDL_KEYWORDS = {k.lower() for k in """
abstract any alias attribute bitfield bitmask bitset boolean case char component connector const
consumes context custom default double exception emits enum eventtype factory FALSE finder fixed
float getraises getter home import in inout interface local long manages map mirrorport module
multiple native Object octet oneway out primarykey private port porttype provides public publishes
raises readonly setraises setter sequence short string struct supports switch TRUE truncatable
typedef typeid typename typeprefix unsigned union uses ValueBase valuetype void wchar wstring
int8 uint8 int16 int32 int64 uint16 uint32 uint64
""".split()}


def describe(pkg, name, text):
    spec = parse_message_string(pkg, name, text)
    return {
        "fields": [[f.name, str(f.type)] for f in spec.fields],
        "constants": {c.name: c.value for c in spec.constants},
        "idl_keyword_collisions": [f.name for f in spec.fields if f.name.lower() in IDL_KEYWORDS],
    }


def own(name):
    res = describe("acrobot_msgs", name, (ROOT / "acrobot_msgs" / "msg" / f"{name}.msg").read_text(encoding="utf-8"))
    with tempfile.TemporaryDirectory() as tmp, contextlib.redirect_stdout(io.StringIO()):
        idl = convert_msg_to_idl(ROOT / "acrobot_msgs", "acrobot_msgs", pathlib.Path("msg") / f"{name}.msg", pathlib.Path(tmp))
        content = parse_idl_file(IdlLocator(pathlib.Path(tmp), idl.name)).content
    (msg,) = content.get_elements_of_type(Message)
    res["idl_members"] = [m.name for m in msg.structure.members]
    res["idl_constants"] = {c.name: c.value for c in msg.constants}
    return res


def main():
    req = json.load(sys.stdin)
    out = {}
    for full in req["types"]:
        pkg, _, name = full.split("/")
        if pkg == "acrobot_msgs":
            out[full] = own(name)
        else:
            path = pathlib.Path(sys.prefix) / "share" / pkg / "msg" / f"{name}.msg"
            if path.exists():
                text = path.read_text(encoding="utf-8")
                out[full] = describe(pkg, name, text) | {"text": text}
            else:
                # No Jazzy wheel on PyPI (tf2_msgs): our upstream text, its fields still parsed by rosidl.
                text = (ROOT / "acrobot_msgs" / "upstream" / pkg / "msg" / f"{name}.msg").read_text(encoding="utf-8")
                out[full] = describe(pkg, name, text) | {"text": None}
    print(json.dumps({"types": out}))


if __name__ == "__main__":
    main()
