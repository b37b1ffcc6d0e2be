"""`record` writes real rosbag2 MCAP bags: read back with `rosbags` and the `mcap` package.

rclpy publishes N messages on each default topic; the recorder is stopped with SIGINT (clean
finish) or SIGKILL (then `record --recover`); counts and contents must equal what was published.
The recorder runs as a child of the `stack` fixture; `ros` (conftest) is the rclpy side.
"""

from __future__ import annotations

import signal
from pathlib import Path

import pytest

from harness import binary

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("rosbags")
pytest.importorskip("mcap")

from builtin_interfaces.msg import Time  # noqa: E402
from geometry_msgs.msg import Vector3, Wrench, WrenchStamped  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Header, String  # noqa: E402

RELIABLE_10 = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
PYTYPES = {
    "sensor_msgs/msg/JointState": JointState,
    "geometry_msgs/msg/WrenchStamped": WrenchStamped,
    "std_msgs/msg/String": String,
}


@pytest.fixture
def recorder() -> Path:
    return binary("record")


def state(i: int) -> JointState:
    return JointState(
        header=Header(stamp=Time(sec=i // 30, nanosec=(i % 30) * 33333333), frame_id=""),
        name=["ankle"], position=[0.01 * i], velocity=[-0.5 * i], effort=[float(i)],
    )


def command(i: int) -> JointState:
    return JointState(header=Header(stamp=Time(sec=i), frame_id="lqr"), name=["ankle"],
                      effort=[-320.0 * i])


def impulse(i: int) -> WrenchStamped:
    return WrenchStamped(header=Header(stamp=Time(sec=i), frame_id="world"),
                         wrench=Wrench(torque=Vector3(x=1.0, y=float(i), z=0.0)))


def publish_all(ros, n: int, pubs: dict, wait_for_recorder: bool = True) -> dict[str, list]:
    """Publish n messages on /joint_states, /joint_command, /impulse; return what was sent."""
    if wait_for_recorder:
        assert ros.spin_until(
            lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), timeout=15
        ), "recorder's subscriptions not discovered"
        ros.spin_for(0.5)
    sent: dict[str, list] = {"/joint_states": [], "/joint_command": [], "/impulse": []}
    for i in range(n):
        for topic, make in (("/joint_states", state), ("/joint_command", command), ("/impulse", impulse)):
            m = make(i)
            pubs[topic].publish(m)
            sent[topic].append(m)
        ros.spin_for(0.02)
    return sent


def make_publishers(node) -> dict:
    return {
        "/joint_states": node.create_publisher(JointState, "/joint_states", RELIABLE_10),
        "/joint_command": node.create_publisher(JointState, "/joint_command", RELIABLE_10),
        "/impulse": node.create_publisher(WrenchStamped, "/impulse", RELIABLE_10),
    }


def read_with_rosbags(bag: Path) -> dict[str, list]:
    """Every message, deserialised by rosbags from the bag's own ros2msg schemas."""
    from rosbags.highlevel import AnyReader

    out: dict[str, list] = {}
    with AnyReader([bag]) as reader:
        for conn in reader.connections:
            assert conn.msgdef.data, f"{conn.topic}: no message definition in bag"
        for conn, _t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            assert type(msg).__name__ == conn.msgtype.replace("/", "__")
            out.setdefault(conn.topic, []).append(msg)
    return out


def read_with_mcap(path: Path, truncated: bool = False):
    """(profile, {topic: [rclpy msg]}, channels, schemas) via the mcap package.

    truncated=True is for a killed recorder's file (no summary, no footer): make_reader's seeking
    reader needs the footer, but the streaming NonSeekingReader reads every complete record up to
    the cut, then raises EndOfFile (messages must be taken unsorted, as they stream).
    """
    from mcap.exceptions import EndOfFile
    from mcap.reader import NonSeekingReader, make_reader

    per_topic: dict[str, list] = {}
    channels, schemas = {}, {}
    with path.open("rb") as f:
        if truncated:
            profile = None
            messages = NonSeekingReader(f).iter_messages(log_time_order=False)
        else:
            reader = make_reader(f)
            profile = reader.get_header().profile
            messages = reader.iter_messages()
        try:
            for schema, channel, message in messages:
                channels[channel.topic] = channel
                schemas[schema.name] = schema
                per_topic.setdefault(channel.topic, []).append(
                    deserialize_message(message.data, PYTYPES[schema.name])
                )
        except EndOfFile:
            if not truncated:
                raise
    return profile, per_topic, channels, schemas


def the_mcap(bag: Path) -> Path:
    files = sorted(bag.glob("*.mcap"))
    assert len(files) == 1, files
    assert files[0].name == f"{bag.name}_0.mcap"
    return files[0]


def test_record_sigint_rosbags_and_mcap(recorder, stack, ros, tmp_path):
    n = 25
    node = ros.add_node("py_record_talker")
    latched = node.create_publisher(String, "/active_controller", LATCHED)
    # Published before the recorder exists: transient local must still get it into the bag.
    latched.publish(String(data="open_loop"))
    ros.spin_for(0.2)

    bag = tmp_path / "run1"
    rec = stack.start("record", "record", "-o", bag, separate_stderr=True)
    rec.wait_line("RECORDING", timeout=15)
    # Fast DDS resends its transient-local history to a late RustDDS reader only at its next
    # heartbeat (3 s period; measured 3.1 s). The writer keeps only the last value (depth 1), so
    # publishing a new one before that would (correctly) replace "open_loop": wait first.
    ros.spin_for(4.0)
    pubs = make_publishers(node)
    sent = publish_all(ros, n, pubs)
    for name in ("lqr", "gains"):
        latched.publish(String(data=name))
        ros.spin_for(0.3)  # keep-last-1 writer: let each value be acknowledged before the next
    sent["/active_controller"] = [String(data=d) for d in ("open_loop", "lqr", "gains")]
    ros.spin_for(1.0)

    rec.signal(signal.SIGINT)
    assert rec.wait_exit(timeout=10) == 0, rec.stderr_lines()[-10:]
    rec.wait_line("RECORDED", timeout=2)

    # rosbags: metadata.yaml + MCAP, every message deserialised with the right type and count.
    got = read_with_rosbags(bag)
    assert {k: len(v) for k, v in got.items()} == {k: len(v) for k, v in sent.items()}
    for i, m in enumerate(got["/joint_states"]):
        assert list(m.position) == [0.01 * i] and list(m.effort) == [float(i)]
        assert (m.header.stamp.sec, m.header.stamp.nanosec) == (i // 30, (i % 30) * 33333333)
    assert [m.data for m in got["/active_controller"]] == ["open_loop", "lqr", "gains"]
    assert [m.wrench.torque.y for m in got["/impulse"]] == [float(i) for i in range(n)]

    # mcap package: profile / encodings / QoS metadata; raw CDR decodes in rclpy to what was sent.
    profile, per_topic, channels, schemas = read_with_mcap(the_mcap(bag))
    assert profile == "ros2"
    assert {s.encoding for s in schemas.values()} == {"ros2msg"}
    assert set(schemas) == set(PYTYPES)
    for topic, ch in channels.items():
        assert ch.message_encoding == "cdr"
        assert "offered_qos_profiles" in ch.metadata
        assert "reliability: reliable" in ch.metadata["offered_qos_profiles"]
    assert "durability: transient_local" in channels["/active_controller"].metadata["offered_qos_profiles"]
    for topic, msgs in sent.items():
        assert per_topic[topic] == msgs, topic

    # metadata.yaml is what rosbag2 writes.
    from ruamel.yaml import YAML

    meta = YAML(typ="safe").load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == [f"{bag.name}_0.mcap"]
    assert meta["message_count"] == sum(len(v) for v in sent.values())
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert counts == {k: len(v) for k, v in sent.items()}
    for t in meta["topics_with_message_count"]:
        assert t["topic_metadata"]["serialization_format"] == "cdr"
        assert t["topic_metadata"]["offered_qos_profiles"][0]["history"] == "keep_last"
    assert meta["duration"]["nanoseconds"] > 0


def test_record_sigkill_loses_at_most_last_chunk(recorder, stack, ros, tmp_path):
    n = 40
    bag = tmp_path / "killed"
    rec = stack.start("record", "record", "-o", bag, "--flush-interval-ms", "200", separate_stderr=True)
    rec.wait_line("RECORDING", timeout=15)
    node = ros.add_node("py_record_kill")
    sent = publish_all(ros, n, make_publishers(node))
    ros.spin_for(1.0)  # > flush interval: everything received is on disk in closed chunks
    rec.signal(signal.SIGKILL)
    rec.wait_exit(timeout=5)
    path = the_mcap(bag)

    # The killed file has no summary/footer; the mcap package still streams every closed chunk.
    with pytest.raises(Exception):  # noqa: B017 - documents that a seeking reader needs the footer
        read_with_mcap(path)
    _profile, per_topic, _ch, _s = read_with_mcap(path, truncated=True)
    for topic, msgs in sent.items():
        assert per_topic.get(topic, []) == msgs, f"{topic}: {len(per_topic.get(topic, []))}/{n}"

    # metadata.yaml exists (rewritten at each flush) with the counts of the last flush.
    assert (bag / "metadata.yaml").is_file()

    # rosbags needs the footer: after `record --recover` it reads everything.
    out = stack.run("recover", "record", "--recover", bag, timeout=30)
    assert out.returncode == 0, out.output()
    assert "recovered" in out.stdout()
    got = read_with_rosbags(bag)
    assert {k: len(v) for k, v in got.items()} == {k: n for k in sent}
    _profile, per_topic, _ch, _s = read_with_mcap(path)
    for topic, msgs in sent.items():
        assert per_topic[topic] == msgs


def test_record_max_duration_and_refuses_existing_bag(recorder, stack, tmp_path):
    bag = tmp_path / "short"
    rec = stack.start("record", "record", "-o", bag, "--max-duration", "1", "/joint_states",
                      separate_stderr=True)
    rec.wait_line("RECORDING", timeout=15)
    assert rec.wait_exit(timeout=15) == 0
    assert (bag / f"{bag.name}_0.mcap").is_file() and (bag / "metadata.yaml").is_file()
    again = stack.start("record", "record", "-o", bag, separate_stderr=True)
    assert again.wait_exit(timeout=15) != 0
    assert any("already exists" in line for line in again.stderr_lines())
