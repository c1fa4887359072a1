#!/usr/bin/env python3
"""Round-trip latency of the same exchange on Cyclone DDS (Python `cyclonedds`), timed here.

Two participants in this process: the "simulator" writes sensor_msgs/JointState on rt/joint_states,
an "controller" thread takes it and answers std_msgs/Float64 on rt/acrobot/effort; the simulator side
waits for the answer (waitset) and times publish -> answer received. Reliable, KeepLast(10), loopback.

args: --n N (round trips, default 1000), --warmup W
stdout: {"n", "median_us", "p99_us", "mean_us", "cyclonedds_version"}
"""
import argparse
import importlib.metadata
import json
import os
import statistics
import sys
import threading
import time

from cyclonedds.core import Policy, Qos, ReadCondition, SampleState, ViewState, InstanceState, WaitSet
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


# The ROS 2 DDS types, defined once in the interop peer.
from dds_cyclone_node import Float64, Header, JointState, Time  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--warmup", type=int, default=100)
    a = ap.parse_args()
    if os.environ.get("ACROBOT_NETNS") != "1" and os.environ.get("ACROBOT_ALLOW_HOST_NETWORK") != "1":
        print("refusing to open a DDS participant outside scripts/netns-run", file=sys.stderr)
        sys.exit(2)
    os.environ.setdefault(
        "CYCLONEDDS_URI",
        "<CycloneDDS><Domain><General><Interfaces><NetworkInterface name=\"lo\" multicast=\"true\"/>"
        "</Interfaces></General></Domain></CycloneDDS>",
    )
    domain = int(os.environ.get("ROS_DOMAIN_ID", "0"))
    qos = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.Durability.Volatile, Policy.History.KeepLast(10))
    sim, ctl = DomainParticipant(domain), DomainParticipant(domain)
    js_w = DataWriter(sim, Topic(sim, "rt/joint_states", JointState), qos=qos)
    ef_r = DataReader(sim, Topic(sim, "rt/acrobot/effort", Float64), qos=qos)
    js_r = DataReader(ctl, Topic(ctl, "rt/joint_states", JointState), qos=qos)
    ef_w = DataWriter(ctl, Topic(ctl, "rt/acrobot/effort", Float64), qos=qos)
    stop = threading.Event()

    def controller():
        ws = WaitSet(ctl)
        ws.attach(ReadCondition(js_r, SampleState.Any | ViewState.Any | InstanceState.Any))
        while not stop.is_set():
            ws.wait(duration(milliseconds=100))
            for s in js_r.take(N=10):
                if isinstance(s, JointState):
                    ef_w.write(Float64(data=-(10.0 * s.position[0] + 2.0 * s.velocity[0])))

    th = threading.Thread(target=controller, daemon=True)
    th.start()
    ws = WaitSet(sim)
    ws.attach(ReadCondition(ef_r, SampleState.Any | ViewState.Any | InstanceState.Any))
    # Wait for matching both ways.
    t0 = time.monotonic()
    while time.monotonic() - t0 < 20:
        js_w.write(JointState(Header(Time(0, 0), ""), ["shoulder", "elbow"], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]))
        ws.wait(duration(milliseconds=50))
        if ef_r.take(N=10):
            break
    time.sleep(0.1)
    ef_r.take(N=100)
    samples = []
    for k in range(a.warmup + a.n):
        msg = JointState(Header(Time(k, 0), ""), ["shoulder", "elbow"], [0.1 * k, 0.2], [0.0, 0.0], [0.0, 0.0])
        start = time.perf_counter()
        js_w.write(msg)
        got = False
        while not got:
            ws.wait(duration(seconds=1))
            got = any(isinstance(s, Float64) for s in ef_r.take(N=10))
        dt = time.perf_counter() - start
        if k >= a.warmup:
            samples.append(dt * 1e6)
    stop.set()
    samples.sort()
    print(json.dumps({
        "n": len(samples),
        "median_us": statistics.median(samples),
        "p99_us": samples[int(0.99 * (len(samples) - 1))],
        "mean_us": statistics.fmean(samples),
        "cyclonedds_version": importlib.metadata.version("cyclonedds"),
    }))


if __name__ == "__main__":
    main()
