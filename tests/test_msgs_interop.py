"""Interop of the Rust `msgs` crate with real rclpy (Fast DDS), both directions.

Uses the test-fixture binary `msgs_interop_probe` (msgs/src/bin/msgs_interop_probe.rs), which
publishes / echoes / serves the msgs types with the QoS profiles of msgs::qos. The probe runs as a
child of the `stack` fixture; `ros` (conftest) is the rclpy side, in its own context on the stack's
domain.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import pytest

from harness import binary, wait_until

rclpy = pytest.importorskip("rclpy")

from builtin_interfaces.msg import Time  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # noqa: E402
from geometry_msgs.msg import Vector3, Wrench, WrenchStamped  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Header, String  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402

SEPARATOR = "=" * 80
RELIABLE_10 = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)

TYPES = {
    "builtin_interfaces/msg/Time": Time,
    "std_msgs/msg/Header": Header,
    "std_msgs/msg/String": String,
    "sensor_msgs/msg/JointState": JointState,
    "geometry_msgs/msg/Vector3": Vector3,
    "geometry_msgs/msg/Wrench": Wrench,
    "geometry_msgs/msg/WrenchStamped": WrenchStamped,
    "rosgraph_msgs/msg/Clock": Clock,
    "diagnostic_msgs/msg/DiagnosticArray": DiagnosticArray,
    "diagnostic_msgs/msg/DiagnosticStatus": DiagnosticStatus,
    "diagnostic_msgs/msg/KeyValue": KeyValue,
}


PROBE = "msgs_interop_probe"


@pytest.fixture
def probe() -> Path:
    return binary(PROBE)


def run_probe(stack, *args: str, timeout: float = 10.0) -> str:
    """The probe's stdout for one command; it must exit 0 within `timeout` s."""
    p = stack.run("probe", PROBE, *args, timeout=timeout)
    assert p.returncode == 0, f"{PROBE} {' '.join(args)} exited {p.returncode}: {p.stderr_lines()[-5:]}"
    return p.stdout()


def json_lines(child) -> list[dict]:
    """The JSON objects the probe printed, one per stdout line."""
    return [json.loads(line) for line in child.stdout_lines() if line.startswith("{")]


# --- helpers converting rclpy messages to the probe's JSON (serde form of msgs structs) ---


def stamp_json(t: Time) -> dict:
    return {"sec": t.sec, "nanosec": t.nanosec}


def header_json(h: Header) -> dict:
    return {"stamp": stamp_json(h.stamp), "frame_id": h.frame_id}


def joint_state_json(m: JointState) -> dict:
    return {
        "header": header_json(m.header),
        "name": list(m.name),
        "position": list(m.position),
        "velocity": list(m.velocity),
        "effort": list(m.effort),
    }


def vec_json(v: Vector3) -> dict:
    return {"x": v.x, "y": v.y, "z": v.z}


def wrench_stamped_json(m: WrenchStamped) -> dict:
    return {
        "header": header_json(m.header),
        "wrench": {"force": vec_json(m.wrench.force), "torque": vec_json(m.wrench.torque)},
    }


def diag_json(m: DiagnosticArray) -> dict:
    return {
        "header": header_json(m.header),
        "status": [
            {
                "level": s.level[0] if isinstance(s.level, bytes) else s.level,
                "name": s.name,
                "message": s.message,
                "hardware_id": s.hardware_id,
                "values": [{"key": kv.key, "value": kv.value} for kv in s.values],
            }
            for s in m.status
        ],
    }


def level_int(level) -> int:
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


# --- schema and CDR (no DDS) ----------------------------------------------------------------


def get_package_share_directory(pkg: str) -> str:
    """ament's share dir, or <venv>/share/<pkg> when AMENT_PREFIX_PATH is unset (pip-installed ROS)."""
    if os.environ.get("AMENT_PREFIX_PATH"):
        from ament_index_python.packages import get_package_share_directory as ament_share

        return ament_share(pkg)
    share = Path(sys.prefix, "share", pkg)
    if not share.is_dir():
        pytest.skip(f"no installed .msg files for {pkg} under {share}")
    return str(share)


@pytest.mark.parametrize("msgtype", sorted(TYPES))
def test_schema_is_installed_msg_text_and_parses(probe, stack, msgtype):
    """The ros2msg schema = the Kilted .msg files verbatim, joined as rosbag2 does; rosbags parses it."""
    from rosbags.typesys import get_types_from_msg

    schema = run_probe(stack, "schema", "--type", msgtype)
    parts = schema.split("\n" + SEPARATOR + "\n")
    pkg, _, name = msgtype.split("/")
    top = Path(get_package_share_directory(pkg), "msg", f"{name}.msg").read_text()
    assert parts[0] == top
    seen = set()
    for part in parts[1:]:
        head, _, text = part.partition("\n")
        assert head.startswith("MSG: ")
        dep = head[len("MSG: ") :]
        assert dep not in seen
        seen.add(dep)
        dpkg, dname = dep.split("/")[0], dep.split("/")[-1]
        assert text == Path(get_package_share_directory(dpkg), "msg", f"{dname}.msg").read_text()
    types = get_types_from_msg(schema, msgtype)
    assert msgtype in types
    # Field names agree with rclpy's generated class.
    fields = [f[0] for f in types[msgtype][1]]
    assert fields == list(TYPES[msgtype].get_fields_and_field_types().keys())


def test_cdr_bytes_decode_in_rclpy(probe, stack):
    js = {
        "header": {"stamp": {"sec": 7, "nanosec": 33333333}, "frame_id": "lqr"},
        "name": ["ankle"],
        "position": [0.25],
        "velocity": [-1.5],
        "effort": [3.0e-7],
    }
    raw = bytes.fromhex(
        run_probe(stack, "cdr", "--type", "sensor_msgs/msg/JointState", "--json", json.dumps(js)).strip()
    )
    assert raw[:4] == b"\x00\x01\x00\x00"
    m = deserialize_message(raw, JointState)
    assert joint_state_json(m) == js
    diag = {
        "header": {"stamp": {"sec": 1, "nanosec": 2}, "frame_id": ""},
        "status": [
            {
                "level": 2,
                "name": "sim",
                "message": "bad",
                "hardware_id": "hw",
                "values": [{"key": "k", "value": "v"}],
            }
        ],
    }
    raw = bytes.fromhex(
        run_probe(
            stack, "cdr", "--type", "diagnostic_msgs/msg/DiagnosticArray", "--json", json.dumps(diag)
        ).strip()
    )
    m = deserialize_message(raw, DiagnosticArray)
    assert level_int(m.status[0].level) == level_int(DiagnosticStatus.ERROR) == 2
    assert diag_json(m) == diag


# --- DDS: Rust -> rclpy -----------------------------------------------------------------------


def rust_to_rclpy(stack, ros, msgtype, topic, template, count, qos, pyqos, pycls):
    node = ros.add_node("py_listener")
    got = []
    node.create_subscription(pycls, topic, got.append, pyqos)
    child = stack.start(
        "probe", PROBE, "pub", "--type", msgtype, "--topic", topic, "--json", template,
        "--count", str(count), "--interval-ms", "20", *(["--qos", qos] if qos else []),
        separate_stderr=True,
    )
    assert ros.spin_until(lambda: len(got) >= count, timeout=15), (
        f"got {len(got)} of {count}; probe: {child.stdout_lines()[-5:]} {child.stderr_lines()[-5:]}"
    )
    return got


def test_joint_state_rust_to_rclpy(probe, stack, ros):
    t = ('{"header":{"stamp":{"sec":{i},"nanosec":33333333},"frame_id":"sim"},'
         '"name":["ankle"],"position":[0.{i}],"velocity":[-{i}.5],"effort":[1e-9]}')
    got = rust_to_rclpy(stack, ros, "sensor_msgs/msg/JointState", "/joint_states",
                        t, 5, None, RELIABLE_10, JointState)
    for i, m in enumerate(got[:5]):
        assert m.header.stamp.sec == i and m.header.stamp.nanosec == 33333333
        assert m.header.frame_id == "sim"
        assert list(m.name) == ["ankle"]
        assert list(m.position) == [float(f"0.{i}")]
        assert list(m.velocity) == [-(i + 0.5)]
        assert list(m.effort) == [1e-9]


def test_wrench_stamped_rust_to_rclpy(probe, stack, ros):
    t = ('{"header":{"stamp":{"sec":2,"nanosec":{i}},"frame_id":"world"},'
         '"wrench":{"force":{"x":0.0,"y":0.0,"z":0.0},"torque":{"x":1.0,"y":{i}.25,"z":-3.0}}}')
    got = rust_to_rclpy(stack, ros, "geometry_msgs/msg/WrenchStamped", "/impulse",
                        t, 3, None, RELIABLE_10, WrenchStamped)
    for i, m in enumerate(got[:3]):
        assert m.header.stamp.nanosec == i
        assert (m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z) == (1.0, i + 0.25, -3.0)


def test_diagnostics_rust_to_rclpy(probe, stack, ros):
    t = ('{"header":{"stamp":{"sec":{i},"nanosec":0},"frame_id":""},"status":[{"level":1,'
         '"name":"sim","message":"ok {i}","hardware_id":"","values":[{"key":"ticks","value":"{i}"}]}]}')
    got = rust_to_rclpy(stack, ros, "diagnostic_msgs/msg/DiagnosticArray", "/diagnostics",
                        t, 3, None, RELIABLE_10, DiagnosticArray)
    for i, m in enumerate(got[:3]):
        s = m.status[0]
        assert level_int(s.level) == 1
        assert (s.name, s.message) == ("sim", f"ok {i}")
        assert [(kv.key, kv.value) for kv in s.values] == [("ticks", str(i))]


def test_active_controller_latched_late_joiner_rclpy(probe, stack, ros):
    """Rust publishes once (transient local); an rclpy subscriber that joins later still gets it."""
    child = stack.start(
        "probe", PROBE, "pub", "--type", "std_msgs/msg/String", "--topic", "/active_controller",
        "--json", '{"data":"lqr"}', "--count", "1", "--wait-sub-s", "0", "--linger-s", "20",
        separate_stderr=True,
    )
    child.wait_line("SENT 0", timeout=10)
    time.sleep(1.0)  # the subscriber below did not exist when the value was published
    node = ros.add_node("py_late")
    got = []
    node.create_subscription(String, "/active_controller", got.append, LATCHED)
    assert ros.spin_until(lambda: got, timeout=10), "late joiner did not get the latched value"
    assert got[0].data == "lqr"


# --- DDS: rclpy -> Rust -----------------------------------------------------------------------


def rclpy_to_rust(stack, ros, msgtype, topic, pycls, msgs, pyqos, qos=None):
    child = stack.start(
        "probe", PROBE, "echo", "--type", msgtype, "--topic", topic, "--count", str(len(msgs)),
        "--timeout-s", "20", *(["--qos", qos] if qos else []),
        separate_stderr=True,
    )
    child.wait_line("READY", timeout=10)
    node = ros.add_node("py_talker")
    pub = node.create_publisher(pycls, topic, pyqos)
    assert ros.spin_until(lambda: pub.get_subscription_count() > 0, timeout=10)
    ros.spin_for(0.3)
    for m in msgs:
        pub.publish(m)
        ros.spin_for(0.02)
    wait_until(lambda: len(json_lines(child)) >= len(msgs), 15, interval=0.1)
    received = json_lines(child)[: len(msgs)]
    assert len(received) == len(msgs), f"{received} {child.stderr_lines()[-5:]}"
    return received


def test_joint_command_rclpy_to_rust(probe, stack, ros):
    msgs = [
        JointState(
            header=Header(stamp=Time(sec=i, nanosec=66666667), frame_id="gains"),
            name=["ankle"], effort=[-320.0 * i + 0.125],
        )
        for i in range(4)
    ]
    got = rclpy_to_rust(stack, ros, "sensor_msgs/msg/JointState", "/joint_command",
                        JointState, msgs, RELIABLE_10)
    assert got == [joint_state_json(m) for m in msgs]


def test_impulse_rclpy_to_rust(probe, stack, ros):
    msgs = [
        WrenchStamped(
            header=Header(stamp=Time(sec=3, nanosec=i), frame_id="world"),
            wrench=Wrench(torque=Vector3(x=1.0, y=0.0, z=float(i))),
        )
        for i in range(3)
    ]
    got = rclpy_to_rust(stack, ros, "geometry_msgs/msg/WrenchStamped", "/impulse",
                        WrenchStamped, msgs, RELIABLE_10)
    assert got == [wrench_stamped_json(m) for m in msgs]


def test_diagnostics_rclpy_to_rust(probe, stack, ros):
    m = DiagnosticArray(
        header=Header(stamp=Time(sec=9, nanosec=1)),
        status=[
            DiagnosticStatus(level=DiagnosticStatus.STALE, name="a", message="m", hardware_id="h",
                             values=[KeyValue(key="x", value="1"), KeyValue(key="y", value="")]),
            DiagnosticStatus(level=DiagnosticStatus.OK, name="b"),
        ],
    )
    got = rclpy_to_rust(stack, ros, "diagnostic_msgs/msg/DiagnosticArray", "/diagnostics",
                        DiagnosticArray, [m], RELIABLE_10)
    assert got == [diag_json(m)]
    assert got[0]["status"][0]["level"] == 3


def test_string_latched_rclpy_to_late_rust(probe, stack, ros):
    """rclpy publishes a transient-local String before the Rust subscriber exists; Rust still gets it."""
    node = ros.add_node("py_latcher")
    pub = node.create_publisher(String, "/active_controller", LATCHED)
    pub.publish(String(data="open_loop"))
    ros.spin_for(0.5)
    child = stack.start(
        "probe", PROBE, "echo", "--type", "std_msgs/msg/String", "--topic", "/active_controller",
        "--count", "1", "--timeout-s", "15",
        separate_stderr=True,
    )
    deadline = time.monotonic() + 15
    line = None
    while time.monotonic() < deadline and line is None:
        ros.spin_for(0.05)
        for candidate in child.stdout_lines():
            if candidate.startswith("{"):
                line = candidate
    assert line is not None, child.stderr_lines()[-5:]
    assert json.loads(line) == {"data": "open_loop"}


# --- /clock drives an rclpy use_sim_time node -------------------------------------------------


def test_clock_drives_use_sim_time_node(probe, stack, ros):
    rate = 50
    start_sec = 1000
    node = ros.add_node(
        "py_sim_time",
        parameter_overrides=[Parameter("use_sim_time", Parameter.Type.BOOL, True)],
    )
    seen = []
    # Our own /clock subscription with the ROS ClockQoS (best effort, depth 1), like TimeSource's.
    node.create_subscription(
        Clock, "/clock", seen.append, QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    )
    stack.start("probe", PROBE, "clock", "--rate-hz", str(rate), "--start-sec", str(start_sec),
                "--duration-s", "8", separate_stderr=True)
    assert ros.spin_until(lambda: len(seen) >= 20, timeout=10), f"only {len(seen)} /clock messages"
    now_ns = node.get_clock().now().nanoseconds
    last = seen[-1].clock
    last_ns = last.sec * 10**9 + last.nanosec
    # The node's clock is sim time: near start_sec, not wall time, and on the tick grid.
    assert start_sec * 10**9 <= now_ns < (start_sec + 8) * 10**9, now_ns
    # Within a few ticks of the newest /clock we saw (slack for a loaded machine).
    assert abs(now_ns - last_ns) <= 10 * 10**9 // rate, (now_ns, last_ns)
    tick = round(now_ns * rate / 1e9)
    assert (tick * 10**9 + rate // 2) // rate == now_ns, "sim time is not on the 50 Hz grid"
    # And it advances with /clock.
    ros.spin_for(0.5)
    later = node.get_clock().now().nanoseconds
    # It advances with /clock (bounds loose: a loaded 2-core machine delays spinning).
    assert 0.2e9 < later - now_ns < 3e9, later - now_ns


# --- std_srvs servers in Rust, called from rclpy ----------------------------------------------


def test_trigger_and_set_bool_servers(probe, stack, ros):
    child = stack.start("probe", PROBE, "serve", "--duration-s", "30", separate_stderr=True)
    child.wait_line("READY", timeout=10)
    node = ros.add_node("py_client")
    trigger = node.create_client(Trigger, "/probe/trigger")
    set_bool = node.create_client(SetBool, "/probe/set_bool")
    assert ros.spin_until(lambda: trigger.service_is_ready() and set_bool.service_is_ready(), 10)

    def call(client, request):
        fut = client.call_async(request)
        assert ros.spin_until(fut.done, timeout=10), "no response"
        return fut.result()

    r = call(trigger, Trigger.Request())
    assert r.success and r.message == "triggered 1"
    r = call(trigger, Trigger.Request())
    assert r.success and r.message == "triggered 2"
    r = call(set_bool, SetBool.Request(data=True))
    assert r.success and r.message == "data=true"
    r = call(set_bool, SetBool.Request(data=False))
    assert not r.success and r.message == "data=false"
