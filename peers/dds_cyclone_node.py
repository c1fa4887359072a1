#!/usr/bin/env python3
"""Cyclone DDS (Python `cyclonedds`) as an independent ROS 2 peer of the Acrobot graph.

What `ros2 topic echo /joint_states` / `ros2 topic pub /acrobot/effort` do under rmw_cyclonedds_cpp:
types registered under their DDS names (`sensor_msgs::msg::dds_::JointState_`, ...), topics with the
`rt/` prefix, Reliable QoS.

* subscribes `rt/joint_states` (Reliable, Volatile, KeepLast 1000) and records every sample;
* subscribes `ros_discovery_info` (rmw_dds_common/ParticipantEntitiesInfo, Reliable, TransientLocal)
  and records every node (namespace, name) announced in it;
* with `--effort U`, publishes std_msgs/Float64 U on `rt/acrobot/effort` every `--every` seconds
  (Reliable, Volatile, KeepLast 10);
* runs `--seconds` seconds (or until `--min-samples` states arrived and then `--after` more seconds);
* reads the builtin topics DCPSPublication / DCPSSubscription and reports every remote endpoint on
  an `rt/` topic with its type name and USER_DATA (where rmw_cyclonedds / rmw_fastrtps put
  `typehash=RIHS01_<hex>;`).

stdout: {"joint_states": [{"sec", "nanosec", "name", "position", "velocity", "effort"}...],
         "nodes": [[ns, name]...], "published": n,
         "endpoints": [{"kind": "publication"|"subscription", "topic", "type", "user_data", "participant"}],
         "cyclonedds_version": ...}
"""
import argparse
import importlib.metadata
import json
import os
import sys
import time
from dataclasses import dataclass

import cyclonedds.idl.annotations as annotate
from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication, BuiltinTopicDcpsSubscription
from cyclonedds.core import Qos, Policy
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float64, int32, sequence, uint8, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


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


# rmw_dds_common (Jazzy): Gid is uint8[16].
@dataclass
@annotate.final
class Gid(IdlStruct, typename="rmw_dds_common::msg::dds_::Gid_"):
    data: array[uint8, 16]


@dataclass
@annotate.final
class NodeEntitiesInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::NodeEntitiesInfo_"):
    node_namespace: str
    node_name: str
    reader_gid_seq: sequence[Gid]
    writer_gid_seq: sequence[Gid]


@dataclass
@annotate.final
class ParticipantEntitiesInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"):
    gid: Gid
    node_entities_info_seq: sequence[NodeEntitiesInfo]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--effort", type=float, default=None)
    ap.add_argument("--every", type=float, default=0.01)
    ap.add_argument("--min-samples", type=int, default=0)
    ap.add_argument("--after", type=float, default=0.5)
    a = ap.parse_args()
    if os.environ.get("ACROBOT_NETNS") != "1" and os.environ.get("ACROBOT_ALLOW_HOST_NETWORK") != "1":
        print("refusing to open a DDS participant outside scripts/netns-run", file=sys.stderr)
        sys.exit(2)
    os.environ.setdefault(
        "CYCLONEDDS_URI",
        "<CycloneDDS><Domain><General><Interfaces><NetworkInterface name=\"lo\" multicast=\"true\"/>"
        "</Interfaces></General></Domain></CycloneDDS>",
    )
    dp = DomainParticipant(int(os.environ.get("ROS_DOMAIN_ID", "0")))
    reliable = Policy.Reliability.Reliable(duration(seconds=1))
    js_topic = Topic(dp, "rt/joint_states", JointState)
    js_reader = DataReader(dp, js_topic, qos=Qos(reliable, Policy.Durability.Volatile, Policy.History.KeepLast(1000)))
    di_topic = Topic(dp, "ros_discovery_info", ParticipantEntitiesInfo)
    di_reader = DataReader(dp, di_topic, qos=Qos(reliable, Policy.Durability.TransientLocal, Policy.History.KeepLast(100)))
    writer = None
    if a.effort is not None:
        ef_topic = Topic(dp, "rt/acrobot/effort", Float64)
        writer = DataWriter(dp, ef_topic, qos=Qos(reliable, Policy.Durability.Volatile, Policy.History.KeepLast(10)))
    builtin = {"publication": BuiltinDataReader(dp, BuiltinTopicDcpsPublication),
               "subscription": BuiltinDataReader(dp, BuiltinTopicDcpsSubscription)}
    endpoints, own = {}, str(dp.guid)
    states, nodes, published = [], set(), 0
    start = time.monotonic()
    enough_at = None
    next_pub = start
    while True:
        now = time.monotonic()
        if now - start > a.seconds:
            break
        if enough_at is not None and now - enough_at > a.after:
            break
        if writer is not None and now >= next_pub:
            writer.write(Float64(data=a.effort))
            published += 1
            next_pub += a.every
        for s in js_reader.take(N=1000):
            if not isinstance(s, JointState):
                continue
            states.append({
                "sec": s.header.stamp.sec, "nanosec": s.header.stamp.nanosec,
                "name": list(s.name), "position": list(s.position),
                "velocity": list(s.velocity), "effort": list(s.effort),
            })
        for p in di_reader.take(N=100):
            if isinstance(p, ParticipantEntitiesInfo):
                for n in p.node_entities_info_seq:
                    nodes.add((n.node_namespace, n.node_name))
        for kind, reader in builtin.items():
            for e in reader.take(N=100):
                if not e.topic_name or str(e.participant_key) == own or not e.topic_name.startswith("rt/"):
                    continue
                ud = e.qos[Policy.Userdata]  # None when the endpoint announced no USER_DATA
                user_data = ud.data if ud is not None else b""
                endpoints[(kind, str(e.key))] = {
                    "kind": kind, "topic": e.topic_name, "type": e.type_name,
                    "user_data": user_data.decode("utf-8", "replace"), "participant": str(e.participant_key),
                }
        if enough_at is None and a.min_samples and len(states) >= a.min_samples:
            enough_at = now
        time.sleep(0.002)
    print(json.dumps({
        "joint_states": states,
        "nodes": sorted(nodes),
        "published": published,
        "endpoints": sorted(endpoints.values(), key=lambda e: (e["topic"], e["kind"], e["participant"])),
        "cyclonedds_version": importlib.metadata.version("cyclonedds"),
    }))


if __name__ == "__main__":
    main()
