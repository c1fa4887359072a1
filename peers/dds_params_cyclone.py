#!/usr/bin/env python3
"""`ros2 param list/get/set/describe` as rmw_cyclonedds_cpp does them, from Cyclone DDS Python.

An independent parameter client for the Acrobot nodes: the `rcl_interfaces` service types written
here from the .srv / .msg definitions (the .msg field orders are checked against the rosbags Jazzy
type store), on the topics rmw_cyclonedds uses — `rq/<node>/<service>Request` and
`rr/<node>/<service>Reply`, types `rcl_interfaces::srv::dds_::<Service>_Request_` / `_Response_` —
with the request header exactly as rmw_cyclonedds writes it (rmw_node.cpp `rmw_send_request`,
serdata.hpp `cdds_request_header_t {uint64_t guid; int64_t seq;}` serialized before the request's
fields, in the same CDR stream): guid = this client's id, seq = 1, 2, 3, ...; a reply belongs to a
request when its header echoes both.

stdin: {"ops": [op...], "states": bool (subscribe rt/joint_states from the start)}. Ops, run in order:
  {"op": "wait", "node": N}                        wait until N's parameter services are matched
  {"op": "list", "node": N, "prefixes": [], "depth": 0}
  {"op": "get", "node": N, "names": [...]}
  {"op": "types", "node": N, "names": [...]}
  {"op": "describe", "node": N, "names": [...]}
  {"op": "set", "node": N, "parameters": [{"name", "type", "value"}...]}   (value "nan"/"inf" allowed)
  {"op": "atomic", "node": N, "parameters": [...]}
  {"op": "probe", "topic": T, "effort_topic": E, "k": k, "x": [4], "period": h}
        publish one JointState stamped k*h with state x on T, return the next Float64 on E
  {"op": "subscribe_states"}                       subscribe rt/joint_states now (a lockstep simulator
                                                   waiting for this reader starts its run)
  {"op": "wait_states", "n": n}                    wait until n JointStates arrived
  {"op": "sleep", "s": s}
Every op's result carries "states_before"/"states_after": how many /joint_states had arrived.
Background: every rcl_interfaces/msg/ParameterEvent on rt/parameter_events; with "states", every
JointState on rt/joint_states (stamp and effort).

stdout: {"ops": [...], "events": [...], "joint_states": [...], "msg_fields_match": bool, "mismatch": [...]}
(non-finite floats as the strings "nan", "inf", "-inf").
"""
import json
import math
import os
import sys
import time
from dataclasses import dataclass, fields

import cyclonedds.idl.annotations as annotate
from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float64, int32, int64, sequence, uint8, uint32, uint64
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


def msg(name):
    return f"rcl_interfaces::msg::dds_::{name}_"


def srv(name):
    return f"rcl_interfaces::srv::dds_::{name}_"


@dataclass
@annotate.final
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


# rcl_interfaces/msg (Jazzy), field order of the .msg files.
@dataclass
@annotate.final
class ParameterValue(IdlStruct, typename=msg("ParameterValue")):
    type: uint8
    bool_value: bool
    integer_value: int64
    double_value: float64
    string_value: str
    byte_array_value: sequence[uint8]
    bool_array_value: sequence[bool]
    integer_array_value: sequence[int64]
    double_array_value: sequence[float64]
    string_array_value: sequence[str]


@dataclass
@annotate.final
class Parameter(IdlStruct, typename=msg("Parameter")):
    name: str
    value: ParameterValue


@dataclass
@annotate.final
class ParameterEvent(IdlStruct, typename=msg("ParameterEvent")):
    stamp: Time
    node: str
    new_parameters: sequence[Parameter]
    changed_parameters: sequence[Parameter]
    deleted_parameters: sequence[Parameter]


@dataclass
@annotate.final
class SetParametersResult(IdlStruct, typename=msg("SetParametersResult")):
    successful: bool
    reason: str


@dataclass
@annotate.final
class FloatingPointRange(IdlStruct, typename=msg("FloatingPointRange")):
    from_value: float64
    to_value: float64
    step: float64


@dataclass
@annotate.final
class IntegerRange(IdlStruct, typename=msg("IntegerRange")):
    from_value: int64
    to_value: int64
    step: uint64


@dataclass
@annotate.final
class ParameterDescriptor(IdlStruct, typename=msg("ParameterDescriptor")):
    name: str
    type: uint8
    description: str
    additional_constraints: str
    read_only: bool
    dynamic_typing: bool
    floating_point_range: sequence[FloatingPointRange, 1]
    integer_range: sequence[IntegerRange, 1]


@dataclass
@annotate.final
class ListParametersResult(IdlStruct, typename=msg("ListParametersResult")):
    names: sequence[str]
    prefixes: sequence[str]


# rcl_interfaces/srv, each with cdds_request_header_t {uint64 guid; int64 seq} first.
@dataclass
@annotate.final
class ListReq(IdlStruct, typename=srv("ListParameters_Request")):
    guid: uint64
    seq: int64
    prefixes: sequence[str]
    depth: uint64


@dataclass
@annotate.final
class ListResp(IdlStruct, typename=srv("ListParameters_Response")):
    guid: uint64
    seq: int64
    result: ListParametersResult


@dataclass
@annotate.final
class GetReq(IdlStruct, typename=srv("GetParameters_Request")):
    guid: uint64
    seq: int64
    names: sequence[str]


@dataclass
@annotate.final
class GetResp(IdlStruct, typename=srv("GetParameters_Response")):
    guid: uint64
    seq: int64
    values: sequence[ParameterValue]


@dataclass
@annotate.final
class TypesReq(IdlStruct, typename=srv("GetParameterTypes_Request")):
    guid: uint64
    seq: int64
    names: sequence[str]


@dataclass
@annotate.final
class TypesResp(IdlStruct, typename=srv("GetParameterTypes_Response")):
    guid: uint64
    seq: int64
    types: sequence[uint8]


@dataclass
@annotate.final
class SetReq(IdlStruct, typename=srv("SetParameters_Request")):
    guid: uint64
    seq: int64
    parameters: sequence[Parameter]


@dataclass
@annotate.final
class SetResp(IdlStruct, typename=srv("SetParameters_Response")):
    guid: uint64
    seq: int64
    results: sequence[SetParametersResult]


@dataclass
@annotate.final
class AtomicReq(IdlStruct, typename=srv("SetParametersAtomically_Request")):
    guid: uint64
    seq: int64
    parameters: sequence[Parameter]


@dataclass
@annotate.final
class AtomicResp(IdlStruct, typename=srv("SetParametersAtomically_Response")):
    guid: uint64
    seq: int64
    result: SetParametersResult


@dataclass
@annotate.final
class DescribeReq(IdlStruct, typename=srv("DescribeParameters_Request")):
    guid: uint64
    seq: int64
    names: sequence[str]


@dataclass
@annotate.final
class DescribeResp(IdlStruct, typename=srv("DescribeParameters_Response")):
    guid: uint64
    seq: int64
    descriptors: sequence[ParameterDescriptor]


@dataclass
@annotate.final
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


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
class Float64(IdlStruct, typename="std_msgs::msg::dds_::Float64_"):
    data: float64


SERVICES = {
    "list": ("list_parameters", ListReq, ListResp),
    "get": ("get_parameters", GetReq, GetResp),
    "types": ("get_parameter_types", TypesReq, TypesResp),
    "describe": ("describe_parameters", DescribeReq, DescribeResp),
    "set": ("set_parameters", SetReq, SetResp),
    "atomic": ("set_parameters_atomically", AtomicReq, AtomicResp),
}
TYPES = ["not_set", "bool", "integer", "double", "string", "byte_array", "bool_array", "integer_array",
         "double_array", "string_array"]


def fields_match():
    """Our .msg dataclasses against the rosbags Jazzy type store (names and order)."""
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    bad = []
    for cls in [ParameterValue, Parameter, ParameterEvent, SetParametersResult, FloatingPointRange, IntegerRange,
                ParameterDescriptor, ListParametersResult]:
        ros = "rcl_interfaces/msg/" + cls.__name__
        theirs = [f[0] for f in ts.fielddefs[ros][1]]
        ours = [f.name for f in fields(cls)]
        if theirs != ours:
            bad.append({"type": ros, "rosbags": theirs, "ours": ours})
    return bad


def num(x):
    if isinstance(x, float) and not math.isfinite(x):
        return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")
    return x


def to_value(p):
    t, v = p["type"], p.get("value")
    pv = ParameterValue(type=TYPES.index(t), bool_value=False, integer_value=0, double_value=0.0, string_value="",
                        byte_array_value=[], bool_array_value=[], integer_array_value=[], double_array_value=[],
                        string_array_value=[])
    if t == "bool":
        pv.bool_value = bool(v)
    elif t == "integer":
        pv.integer_value = int(v)
    elif t == "double":
        pv.double_value = float(v)
    elif t == "string":
        pv.string_value = str(v)
    elif t == "bool_array":
        pv.bool_array_value = [bool(x) for x in v]
    elif t == "integer_array":
        pv.integer_array_value = [int(x) for x in v]
    elif t == "double_array":
        pv.double_array_value = [float(x) for x in v]
    elif t == "string_array":
        pv.string_array_value = [str(x) for x in v]
    return pv


def from_value(pv):
    t = TYPES[pv.type] if pv.type < len(TYPES) else f"type {pv.type}"
    v = {"bool": pv.bool_value, "integer": pv.integer_value, "double": num(pv.double_value),
         "string": pv.string_value, "bool_array": list(pv.bool_array_value),
         "integer_array": list(pv.integer_array_value),
         "double_array": [num(x) for x in pv.double_array_value],
         "string_array": list(pv.string_array_value), "byte_array": list(pv.byte_array_value)}.get(t)
    return {"type": t, "value": v}


class Client:
    def __init__(self, dp, node, kind, guid):
        name, req_t, resp_t = SERVICES[kind]
        qos = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.Durability.Volatile,
                  Policy.History.KeepLast(100))
        self.req_t = req_t
        self.writer = DataWriter(dp, Topic(dp, f"rq/{node}/{name}Request", req_t), qos=qos)
        self.reader = DataReader(dp, Topic(dp, f"rr/{node}/{name}Reply", resp_t), qos=qos)
        self.guid = guid

    def matched(self):
        return bool(self.writer.get_matched_subscriptions()) and bool(self.reader.get_matched_publications())

    def call(self, seq, timeout, **fields_):
        t0 = time.monotonic()
        while not self.matched():
            if time.monotonic() - t0 > timeout:
                raise RuntimeError("service not matched")
            time.sleep(0.01)
        self.writer.write(self.req_t(guid=self.guid, seq=seq, **fields_))
        while time.monotonic() - t0 < timeout:
            for r in self.reader.take(N=100):
                if r.guid == self.guid and r.seq == seq:
                    return r
            time.sleep(0.002)
        raise RuntimeError(f"no reply to seq {seq} within {timeout} s")


def main():
    if os.environ.get("ACROBOT_NETNS") != "1" and os.environ.get("ACROBOT_ALLOW_HOST_NETWORK") != "1":
        print("refusing to open a DDS participant outside scripts/netns-run", file=sys.stderr)
        sys.exit(2)
    os.environ.setdefault(
        "CYCLONEDDS_URI",
        "<CycloneDDS><Domain><General><Interfaces><NetworkInterface name=\"lo\" multicast=\"true\"/>"
        "</Interfaces></General></Domain></CycloneDDS>",
    )
    plan = json.load(sys.stdin)
    mismatch = fields_match()
    dp = DomainParticipant(int(os.environ.get("ROS_DOMAIN_ID", "0")))
    reliable = Policy.Reliability.Reliable(duration(seconds=1))
    ev_reader = DataReader(dp, Topic(dp, "rt/parameter_events", ParameterEvent),
                           qos=Qos(reliable, Policy.Durability.Volatile, Policy.History.KeepLast(1000)))
    js = [None]

    def subscribe_states():
        if js[0] is None:
            js[0] = DataReader(dp, Topic(dp, "rt/joint_states", JointState),
                               qos=Qos(reliable, Policy.Durability.Volatile, Policy.History.KeepLast(5000)))

    if plan.get("states"):
        subscribe_states()
    guid = int.from_bytes(os.urandom(8), "little") >> 1
    clients, probes, events, states, out = {}, {}, [], [], []
    seq = [0]

    def pump():
        for e in ev_reader.take(N=1000):
            if isinstance(e, ParameterEvent):
                events.append({"node": e.node, "stamp": [e.stamp.sec, e.stamp.nanosec],
                               "new": [{"name": p.name, **from_value(p.value)} for p in e.new_parameters],
                               "changed": [{"name": p.name, **from_value(p.value)} for p in e.changed_parameters],
                               "deleted": [p.name for p in e.deleted_parameters]})
        if js[0] is not None:
            for s in js[0].take(N=5000):
                if isinstance(s, JointState):
                    states.append({"sec": s.header.stamp.sec, "nanosec": s.header.stamp.nanosec,
                                   "effort": [num(x) for x in s.effort]})

    def client(node, kind):
        if (node, kind) not in clients:
            clients[(node, kind)] = Client(dp, node, kind, guid)
        return clients[(node, kind)]

    def call(node, kind, timeout=15.0, **kw):
        # A reply is lost when the server's reply writer has not matched our reader yet (rmw_cyclonedds
        # servers wait up to 100 ms for that match; ros2-client's do not): queries are re-sent with a
        # new seq (they change nothing), sets are sent once.
        attempts = 1 if kind in ("set", "atomic") else 5
        for i in range(attempts):
            seq[0] += 1
            try:
                r = client(node, kind).call(seq[0], timeout if attempts == 1 else timeout / attempts, **kw)
                pump()
                return r
            except RuntimeError:
                if i == attempts - 1:
                    raise

    for op in plan["ops"]:
        pump()
        kind = op["op"]
        res = {"op": kind, "node": op.get("node"), "states_before": len(states)}
        try:
            if kind == "wait":
                for k in SERVICES:
                    client(op["node"], k)
                t0 = time.monotonic()
                while not all(client(op["node"], k).matched() for k in SERVICES):
                    if time.monotonic() - t0 > op.get("timeout", 30.0):
                        raise RuntimeError("parameter services not matched")
                    time.sleep(0.02)
                # Our side matched; give the server's side (its SEDP) time to match our endpoints too.
                time.sleep(op.get("settle", 1.0))
            elif kind == "list":
                r = call(op["node"], "list", prefixes=op.get("prefixes", []), depth=op.get("depth", 0))
                res.update(names=list(r.result.names), prefixes=list(r.result.prefixes))
            elif kind == "get":
                r = call(op["node"], "get", names=op["names"])
                res["values"] = [from_value(v) for v in r.values]
            elif kind == "types":
                r = call(op["node"], "types", names=op["names"])
                res["types"] = [TYPES[t] if t < len(TYPES) else t for t in r.types]
            elif kind == "describe":
                r = call(op["node"], "describe", names=op["names"])
                res["descriptors"] = [{"name": d.name, "type": TYPES[d.type] if d.type < len(TYPES) else d.type,
                                       "description": d.description, "constraints": d.additional_constraints,
                                       "read_only": d.read_only} for d in r.descriptors]
            elif kind in ("set", "atomic"):
                params = [Parameter(name=p["name"], value=to_value(p)) for p in op["parameters"]]
                r = call(op["node"], kind, parameters=params)
                results = r.results if kind == "set" else [r.result]
                res["results"] = [{"successful": x.successful, "reason": x.reason} for x in results]
            elif kind == "probe":
                key = (op["topic"], op["effort_topic"])
                if key not in probes:
                    w = DataWriter(dp, Topic(dp, "rt" + op["topic"], JointState),
                                   qos=Qos(reliable, Policy.Durability.TransientLocal, Policy.History.KeepLast(1)))
                    rd = DataReader(dp, Topic(dp, "rt" + op["effort_topic"], Float64),
                                    qos=Qos(reliable, Policy.Durability.Volatile, Policy.History.KeepLast(100)))
                    probes[key] = (w, rd)
                w, rd = probes[key]
                t0 = time.monotonic()
                while not (w.get_matched_subscriptions() and rd.get_matched_publications()):
                    if time.monotonic() - t0 > 30.0:
                        raise RuntimeError("probe topics not matched")
                    time.sleep(0.01)
                rd.take(N=100)
                ns = round(op["k"] * op["period"] * 1e9)
                x = op["x"]
                state = JointState(header=Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=""),
                                   name=["shoulder", "elbow"], position=[x[0], x[1]], velocity=[x[2], x[3]],
                                   effort=[])
                # Cyclone may match the node's reader before the node has matched this writer (then a volatile
                # reader misses the first sample): resend the same stamp until answered. A controller answers a
                # repeated stamp from its cache, so the answer is the same and no second control step runs.
                got, sent = None, -1.0
                while got is None and time.monotonic() - t0 < 30.0:
                    if time.monotonic() - sent > 0.5:
                        w.write(state)
                        sent = time.monotonic()
                    for s in rd.take(N=10):
                        if isinstance(s, Float64):
                            got = s.data
                    time.sleep(0.002)
                if got is None:
                    raise RuntimeError("no effort answered the probe")
                res["effort"] = num(got)
            elif kind == "subscribe_states":
                subscribe_states()
            elif kind == "wait_states":
                t0 = time.monotonic()
                while len(states) < op["n"] and time.monotonic() - t0 < op.get("timeout", 60.0):
                    time.sleep(0.002)
                    pump()
            elif kind == "sleep":
                t_end = time.monotonic() + op["s"]
                while time.monotonic() < t_end:
                    time.sleep(0.01)
                    pump()
        except RuntimeError as e:
            res["error"] = str(e)
        pump()
        res["states_after"] = len(states)
        out.append(res)
    t_end = time.monotonic() + plan.get("linger", 0.3)
    while time.monotonic() < t_end:
        time.sleep(0.01)
        pump()
    print(json.dumps({"ops": out, "events": events, "joint_states": states, "msg_fields_match": not mismatch,
                      "mismatch": mismatch}))


if __name__ == "__main__":
    main()
