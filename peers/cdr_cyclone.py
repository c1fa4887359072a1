#!/usr/bin/env python3
"""CDR reference: Python cyclonedds (Eclipse Cyclone DDS's own IDL serializer) for the ROS 2 types.

The types are declared as Cyclone IDL structs under their DDS names (what rmw_cyclonedds_cpp
registers, e.g. ``sensor_msgs::msg::dds_::JointState_``), final extensibility, serialized as XCDR1
little-endian with the 4-byte encapsulation header -- the bytes ROS 2 Jazzy puts on the wire.

stdin: ``{"cases": [{"type": "sensor_msgs/msg/JointState", "value": {...}, "rust_hex": "..."?}]}``
stdout: ``{"cases": [{"type": ..., "hex": <Cyclone's bytes>, "decoded": <Cyclone's decode of
rust_hex, when given>}], "cyclonedds_version": ...}``
"""
import importlib.metadata
import json
import sys
from dataclasses import dataclass, asdict

import cyclonedds.idl.annotations as annotate
from cyclonedds.idl import IdlStruct
from cyclonedds.idl._support import Endianness
from cyclonedds.idl.types import float64, int32, sequence, uint8, uint32, uint64


@dataclass
@annotate.final
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
@annotate.final
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
@annotate.final
class Float64(IdlStruct, typename="std_msgs::msg::dds_::Float64_"):
    data: float64


@dataclass
@annotate.final
class JointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Header
    name: sequence[str]
    position: sequence[float64]
    velocity: sequence[float64]
    effort: sequence[float64]


@dataclass
@annotate.final
class Clock(IdlStruct, typename="rosgraph_msgs::msg::dds_::Clock_"):
    clock: Time


@dataclass
@annotate.final
class ControllerStatus(IdlStruct, typename="acrobot_msgs::msg::dds_::ControllerStatus_"):
    header: Header
    controller: str
    mode: str
    effort: float64
    state_stamp: Time
    seq: uint64
    solve_time: float64
    solver_status: uint8
    solver_status_name: str


@dataclass
@annotate.final
class HybridStatus(IdlStruct, typename="acrobot_msgs::msg::dds_::HybridStatus_"):
    header: Header
    mode: str
    active_candidate: str
    effort: float64
    state_stamp: Time
    switch_count: uint32
    last_switch_stamp: Time
    candidates: sequence[str]
    candidate_age: sequence[float64]
    candidate_stale: sequence[bool]
    fallback: bool
    fallback_reason: uint8
    fallback_detail: str


def time(v):
    return Time(sec=int(v["sec"]), nanosec=int(v["nanosec"]))


def header(v):
    return Header(stamp=time(v["stamp"]), frame_id=v["frame_id"])


BUILDERS = {
    "builtin_interfaces/msg/Time": (Time, time),
    "std_msgs/msg/Header": (Header, header),
    "std_msgs/msg/Float64": (Float64, lambda v: Float64(data=float(v["data"]))),
    "rosgraph_msgs/msg/Clock": (Clock, lambda v: Clock(clock=time(v["clock"]))),
    "sensor_msgs/msg/JointState": (JointState, lambda v: JointState(
        header=header(v["header"]), name=list(v["name"]),
        position=[float(x) for x in v["position"]], velocity=[float(x) for x in v["velocity"]],
        effort=[float(x) for x in v["effort"]])),
    "acrobot_msgs/msg/ControllerStatus": (ControllerStatus, lambda v: ControllerStatus(
        header=header(v["header"]), controller=v["controller"], mode=v["mode"], effort=float(v["effort"]),
        state_stamp=time(v["state_stamp"]), seq=int(v["seq"]), solve_time=float(v["solve_time"]),
        solver_status=int(v["solver_status"]), solver_status_name=v["solver_status_name"])),
    "acrobot_msgs/msg/HybridStatus": (HybridStatus, lambda v: HybridStatus(
        header=header(v["header"]), mode=v["mode"], active_candidate=v["active_candidate"],
        effort=float(v["effort"]), state_stamp=time(v["state_stamp"]), switch_count=int(v["switch_count"]),
        last_switch_stamp=time(v["last_switch_stamp"]), candidates=list(v["candidates"]),
        candidate_age=[float(x) for x in v["candidate_age"]], candidate_stale=[bool(x) for x in v["candidate_stale"]],
        fallback=bool(v["fallback"]), fallback_reason=int(v["fallback_reason"]),
        fallback_detail=v["fallback_detail"])),
}


def main():
    req = json.load(sys.stdin)
    out = []
    for case in req["cases"]:
        cls, build = BUILDERS[case["type"]]
        obj = build(case["value"])
        data = obj.serialize(endianness=Endianness.Little, use_version_2=False)
        res = {"type": case["type"], "hex": data.hex()}
        if "rust_hex" in case:
            back = cls.deserialize(bytes.fromhex(case["rust_hex"]))  # version from the header
            res["decoded"] = asdict(back)
        out.append(res)
    print(json.dumps({"cases": out, "cyclonedds_version": importlib.metadata.version("cyclonedds")}))


if __name__ == "__main__":
    main()
