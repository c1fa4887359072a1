"""Independent readers of a recorded bag: Python `mcap` + `mcap-ros2-support`, and `rosbags`.

usage: mcap_read.py FILE.mcap [BAG_DIR]

Prints one JSON object:
  mcap:          header profile/library, schemas, channels (with parsed offered_qos_profiles and
                 topic_type_hash), metadata records, the type_description_hash per topic in the
                 rosbag2 / serialized_metadata record, per-topic counts, sequences, log/publish times and every
                 message decoded by mcap_ros2's read_ros2_messages (as plain dicts)
  rosbags_mcap:  rosbags AnyReader on the bare .mcap: per-topic counts, types, QoS, decoded messages
  rosbags_dir:   the same on the bag directory (when given), with each connection's digest (the
                 metadata.yaml type_description_hash, which AnyReader itself checks against its own
                 hash_rihs01 of the schema: a wrong hash makes it raise), and metadata_yaml: the
                 type_description_hash per topic as parsed from metadata.yaml
"""
import json
import sys
from pathlib import Path

from ruamel.yaml import YAML


def plain(v):
    if isinstance(v, (bool, int, float, str)) or v is None:
        return v
    if isinstance(v, (bytes, bytearray)):
        return list(v)
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    if hasattr(v, "tolist"):
        return plain(v.tolist())
    if isinstance(v, dict):
        return {k: plain(x) for k, x in v.items()}
    slots = getattr(v, "__slots__", None)
    if slots:
        return {k: plain(getattr(v, k)) for k in slots if not k.startswith("_")}
    fields = getattr(v, "__dataclass_fields__", None)
    if fields:
        return {k: plain(getattr(v, k)) for k in fields if not k.startswith("_") and k != "__msgtype__"}
    if hasattr(v, "__dict__"):
        return {k: plain(x) for k, x in vars(v).items() if not k.startswith("_")}
    return str(v)


def read_mcap(path):
    from mcap.reader import make_reader
    from mcap_ros2.reader import read_ros2_messages

    out = {"counts": {}, "messages": {}, "sequences": {}, "log_times": {}, "publish_times": {}}
    with open(path, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        out["profile"] = header.profile
        out["library"] = header.library
        summary = reader.get_summary()
        out["schemas"] = [
            {"id": s.id, "name": s.name, "encoding": s.encoding, "data": s.data.decode()}
            for s in summary.schemas.values()
        ]
        chans = []
        for c in summary.channels.values():
            md = dict(c.metadata)
            qos = None
            if "offered_qos_profiles" in md:
                qos = YAML(typ="safe").load(md["offered_qos_profiles"])
            chans.append(
                {
                    "id": c.id,
                    "topic": c.topic,
                    "message_encoding": c.message_encoding,
                    "schema": summary.schemas[c.schema_id].name if c.schema_id in summary.schemas else None,
                    "metadata_keys": sorted(md.keys()),
                    "qos": qos,
                    "topic_type_hash": md.get("topic_type_hash"),
                }
            )
        out["channels"] = chans
        out["metadata"] = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        serialized = out["metadata"].get("rosbag2", {}).get("serialized_metadata")
        if serialized:
            info = YAML(typ="safe").load(serialized)
            out["serialized_type_hashes"] = {
                t["topic_metadata"]["name"]: t["topic_metadata"].get("type_description_hash")
                for t in info.get("topics_with_message_count") or []
            }
        out["statistics_message_count"] = summary.statistics.message_count if summary.statistics else None
    with open(path, "rb") as f:
        for m in read_ros2_messages(f):
            topic = m.channel.topic
            out["counts"][topic] = out["counts"].get(topic, 0) + 1
            out["messages"].setdefault(topic, []).append(plain(m.ros_msg))
            out["sequences"].setdefault(topic, []).append(m.sequence_count)
            out["log_times"].setdefault(topic, []).append(m.log_time_ns)
            out["publish_times"].setdefault(topic, []).append(m.publish_time_ns)
    return out


def read_rosbags(path):
    from rosbags.highlevel import AnyReader

    out = {"counts": {}, "types": {}, "messages": {}, "qos": {}, "digests": {}}
    with AnyReader([Path(path)]) as reader:
        out["message_count"] = reader.message_count
        for c in reader.connections:
            out["types"][c.topic] = c.msgtype
            out["digests"][c.topic] = c.digest
            ext = getattr(c, "ext", None)
            q = getattr(ext, "offered_qos_profiles", None) or []
            out["qos"][c.topic] = [
                {"reliability": x.reliability.name.lower(), "durability": x.durability.name.lower(),
                 "history": x.history.name.lower(), "depth": x.depth}
                for x in q
            ]
        for conn, _t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            out["counts"][conn.topic] = out["counts"].get(conn.topic, 0) + 1
            out["messages"].setdefault(conn.topic, []).append(plain(msg))
    return out


def main():
    if len(sys.argv) < 2:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    res = {"mcap": read_mcap(sys.argv[1]), "rosbags_mcap": read_rosbags(sys.argv[1])}
    if len(sys.argv) > 2:
        res["rosbags_dir"] = read_rosbags(sys.argv[2])
        meta = YAML(typ="safe").load((Path(sys.argv[2]) / "metadata.yaml").read_text())
        res["metadata_yaml"] = {
            t["topic_metadata"]["name"]: t["topic_metadata"].get("type_description_hash")
            for t in meta["rosbag2_bagfile_information"]["topics_with_message_count"]
        }
    print(json.dumps(res))


if __name__ == "__main__":
    main()
