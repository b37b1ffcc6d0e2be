"""Several robots on one ROS domain, told apart by namespace (`--ros-args -r __ns:=/robotN`).

Each robot is a sim, an active `lqr` and a standby `gains` controller, all started with the
standard ROS 2 arguments; an rclpy node checks the graph, that every loop is closed on its own
topics, that an impulse or a controller switch on one robot leaves the others untouched, that
`-r` remaps and `-p` parameters work end to end, and that unsupported ROS arguments are refused.
"""

from __future__ import annotations

import time

import pytest

from harness import controller_of, diag_values, wait_until

ROBOTS = 4


def ns_args(ns: str, *rules: str) -> list[str]:
    args = ["--ros-args", "-r", f"__ns:={ns}"]
    for r in rules:
        args += ["-r", r]
    return args


def start_robot(stack, ns: str, *rules: str, sim_args=()):
    tag = ns.strip("/")
    stack.start(f"{tag}-lqr", "controller_node", "--law", "lqr", *ns_args(ns, *rules))
    stack.start(f"{tag}-gains", "controller_node", "--law", "gains", *ns_args(ns, *rules))
    stack.start(f"{tag}-sim", "sim_node", "--active", "lqr", *sim_args, *ns_args(ns, *rules))


def in_charge(diags, prefix: str, name: str) -> bool:
    """One of the recorded /diagnostics arrays of sim `prefix` shows `name` in charge."""
    for d in diags.msgs():
        if not any(st.name == f"{prefix}: watchdog" for st in d.status):
            continue
        v = diag_values(d, f"{prefix}: watchdog")
        if v.get("state") == "ok" and v.get("active_controller") == name:
            return True
    return False


def peak_angle(states) -> float:
    return max((abs(m.position[0]) for m in states.msgs()), default=0.0)


def test_robots_on_one_domain_have_their_own_loops(stack, ros_factory):
    names = [f"/robot{i}" for i in range(1, ROBOTS + 1)]
    for ns in names:
        start_robot(stack, ns)
    # The rclpy node joins after the robots: a Fast DDS participant that is already up when
    # nine RustDDS participants start within a second loses some of their SEDP data for good
    # (whatever the namespaces; the interop problem of third_party/PATCHES.md (1)).
    time.sleep(1.0)
    ros = ros_factory()
    diags = ros.record("/diagnostics")
    states = {ns: ros.record(f"{ns}/joint_states") for ns in names}
    cmds = {ns: ros.record(f"{ns}/joint_command") for ns in names}

    # The graph: topics and services under each namespace, nothing at the root.
    for ns in names:
        for t in ("joint_states", "joint_command", "impulse", "active_controller"):
            assert wait_until(lambda: f"{ns}/{t}" in ros.topics(), 15.0), sorted(ros.topics())
    topics = ros.topics()
    for t in ("/joint_states", "/joint_command", "/impulse", "/active_controller"):
        assert t not in topics, f"{t} at the root: {sorted(topics)}"
    assert "/diagnostics" in topics and "/clock" in topics, sorted(topics)
    want = {f"{ns}/{n}/get_parameters" for ns in names for n in ("sim", "lqr", "gains")}
    want |= {f"{ns}/sim/{s}" for ns in names for s in ("pause", "step", "reset")}
    services = lambda: dict(ros.node.get_service_names_and_types())  # noqa: E731
    assert wait_until(lambda: want <= set(services()), 15.0), sorted(want - set(services()))
    for ns in names:
        assert services()[f"{ns}/sim/pause"] == ["std_srvs/srv/SetBool"]
        assert services()[f"{ns}/sim/step"] == ["std_srvs/srv/Trigger"]
    assert not any(s.startswith(("/sim/", "/lqr/", "/gains/")) for s in services()), sorted(services())

    # Every loop closed by its own lqr, each sim's status named by its namespace.
    for ns in names:
        prefix = ns.strip("/") + "/sim"
        assert wait_until(lambda: in_charge(diags, prefix, "lqr"), 20.0), f"{ns}: lqr never in charge"
    # No cross-talk: each robot's commands answer its own sim's instance only.
    for ns in names:
        assert wait_until(lambda: len(states[ns].msgs()) > 5 and len(cmds[ns].msgs()) > 10, 10.0), ns
        instances = {m.header.frame_id for m in states[ns].msgs()}
        assert len(instances) == 1, (ns, instances)
        answered = {m.header.frame_id.split("@", 1)[1] for m in cmds[ns].msgs() if "@" in m.header.frame_id}
        assert answered == instances, (ns, answered, instances)
        assert {controller_of(m) for m in cmds[ns].msgs()} == {"lqr", "gains"}
    all_instances = [next(iter({m.header.frame_id for m in states[ns].msgs()})) for ns in names]
    assert len(set(all_instances)) == ROBOTS, all_instances

    # An impulse on robot1 moves robot1 only.
    for ns in names:
        assert ros.get_param(f"{ns}/sim", "active_controller") == "lqr"
    pub_ready = lambda: ros.publisher("/robot1/impulse").get_subscription_count() >= 1  # noqa: E731
    assert wait_until(pub_ready, 10.0)
    for s in states.values():
        s.clear()
    # Sent again while robot1 has not moved: the sim may match the new writer only after
    # its first sample (the ack wait is then the discovery's, not the stack's).
    for _ in range(4):
        ros.impulse((0.0, 3.0, 0.0), topic="/robot1/impulse", ack_timeout=3.0)
        if wait_until(lambda: peak_angle(states["/robot1"]) > 1e-3, 2.0):
            break
    time.sleep(1.0)
    moved = {ns: peak_angle(states[ns]) for ns in names}
    assert moved["/robot1"] > 1e-3, moved
    for ns in names[1:]:
        assert moved[ns] < 1e-6, f"{ns} moved by robot1's impulse: {moved}"

    # A switch on robot2 changes robot2 only.
    res = ros.set_param("/robot2/sim", "active_controller", "gains")
    assert res.successful, res.reason
    prefix2 = "robot2/sim"
    assert wait_until(lambda: in_charge(diags, prefix2, "gains"), 10.0), "robot2 never switched to gains"
    active2 = ros.record("/robot2/active_controller")
    assert wait_until(lambda: [m.data for m in active2.msgs()][-1:] == ["gains"], 5.0)
    for ns in names:
        want = "gains" if ns == "/robot2" else "lqr"
        assert ros.get_param(f"{ns}/sim", "active_controller") == want, ns
    diags.clear()
    for ns in ("/robot1", "/robot3"):
        prefix = ns.strip("/") + "/sim"
        assert wait_until(lambda: in_charge(diags, prefix, "lqr"), 5.0), f"{ns} left lqr"


def test_remaps_and_parameters_work_end_to_end(stack, ros):
    # Both sides remap joint_states; the sim also gets its name and rate from the ROS section
    # (the later `-p rate_hz` beats the earlier flag).
    rules = ("joint_states:=states",)
    stack.start("lqr", "controller_node", "--law", "lqr", *ns_args("/robot1", *rules))
    stack.start(
        "sim",
        "sim_node",
        "--active",
        "lqr",
        "--rate-hz",
        "20",
        *ns_args("/robot1", *rules, "__node:=plant"),
        "-p",
        "rate_hz:=30.0",
        "-p",
        "fallback:=damp",
    )
    states = ros.record("/robot1/states", like="/joint_states")
    diags = ros.record("/diagnostics")
    assert wait_until(lambda: len(states.msgs()) > 5, 20.0), sorted(ros.topics())
    assert wait_until(lambda: in_charge(diags, "robot1/plant", "lqr"), 20.0), "the remapped loop is not closed"
    topics = ros.topics()
    assert "/robot1/joint_states" not in topics, sorted(topics)
    assert ros.get_param("/robot1/plant", "rate_hz") == 30.0
    assert ros.get_param("/robot1/plant", "fallback") == "damp"
    assert "/robot1/plant/pause" in dict(ros.node.get_service_names_and_types())
    res = ros.call("/robot1/plant/pause", "std_srvs/srv/SetBool", data=True)
    assert res.success, res.message


@pytest.mark.parametrize("exe", ["sim_node", "controller_node", "record"])
def test_unsupported_ros_args_are_refused_with_one_line(stack, exe):
    extra = ["--law", "lqr"] if exe == "controller_node" else (["-o", "/nonexistent/bag"] if exe == "record" else [])
    p = stack.run(f"{exe}-enclave", exe, *extra, "--ros-args", "--enclave", "/secure", timeout=15.0)
    r = p.completed()
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert lines == [f"{exe}: error: --ros-args: --enclave is not supported by this node"], lines


def test_launch_starts_n_robots_and_ctrl_c_stops_them_all(stack, ros_factory):
    import os
    import signal
    import subprocess

    from harness import REPO, bin_dir

    launch = stack.spawn(
        "launch",
        ["bash", str(REPO / "launch_scripts" / "launch.sh"), "--robots", "2", "--controllers", "lqr gains"],
        env={"STACK_BIN_DIR": str(bin_dir())},
    )
    time.sleep(1.0)  # the rclpy node joins after the robots (see the first test)
    ros = ros_factory()
    diags = ros.record("/diagnostics")
    for k in (1, 2):
        assert wait_until(lambda: in_charge(diags, f"robot{k}/sim", "lqr"), 20.0), f"robot{k} loop not closed"
    topics = ros.topics()
    for k in (1, 2):
        for t in ("joint_states", "joint_command", "clock"):
            assert f"/robot{k}/{t}" in topics, sorted(topics)
    assert "/joint_states" not in topics and "/clock" not in topics, sorted(topics)
    children = subprocess.run(["pgrep", "-P", str(launch.pid)], capture_output=True, text=True).stdout.split()
    assert len(children) == 6, children  # 2 × (sim + lqr + gains)
    # To launch.sh alone (Ctrl-C in a terminal reaches the whole group): it must stop the rest.
    os.kill(launch.pid, signal.SIGINT)
    assert launch.wait(10.0) is not None, "launch.sh did not stop on SIGINT"

    def gone(pid: str) -> bool:
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            return True
        # A zombie is gone too (its parent has exited and it waits for init to reap it).
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] == "Z"

    assert wait_until(lambda: all(gone(p) for p in children), 5.0), children


def test_record_in_a_namespace_records_that_robots_topics(stack, tmp_path):
    start_robot(stack, "/robot1")
    start_robot(stack, "/robot2")
    p = stack.run(
        "record",
        "record",
        "-o",
        str(tmp_path / "bag"),
        "--max-duration",
        "4",
        "--ros-args",
        "-r",
        "__ns:=/robot1",
        timeout=30.0,
    )
    r = p.completed()
    assert r.returncode == 0, r.stderr
    line = next(l for l in r.stdout.splitlines() if l.startswith("RECORDED"))
    counts = dict(kv.split("=") for kv in line.split("(", 1)[1].rstrip(")").split(", "))
    assert set(counts) == {
        "/robot1/joint_states",
        "/robot1/joint_command",
        "/robot1/impulse",
        "/robot1/active_controller",
    }, line
    assert int(counts["/robot1/joint_states"]) > 30 and int(counts["/robot1/joint_command"]) > 30, line
    metadata = (tmp_path / "bag" / "metadata.yaml").read_text()
    assert "/robot2/" not in metadata


def test_record_knows_a_robots_topics_by_their_full_names(stack, tmp_path):
    # The sim announces its active controller once, transient local, before record starts: only
    # a reader with the stack's QoS for `/robot2/active_controller` gets that sample.
    start_robot(stack, "/robot2")
    time.sleep(3.0)
    p = stack.run(
        "record",
        "record",
        "-o",
        str(tmp_path / "bag"),
        "--max-duration",
        "3",
        "/robot2/joint_states",
        "/robot2/active_controller",
        timeout=30.0,
    )
    r = p.completed()
    assert r.returncode == 0, r.stderr
    assert "waiting for these topics" not in r.stderr, r.stderr
    line = next(l for l in r.stdout.splitlines() if l.startswith("RECORDED"))
    counts = dict(kv.split("=") for kv in line.split("(", 1)[1].rstrip(")").split(", "))
    assert int(counts["/robot2/active_controller"]) >= 1, line
    assert int(counts["/robot2/joint_states"]) > 30, line
    metadata = (tmp_path / "bag" / "metadata.yaml").read_text()
    assert "sensor_msgs/msg/JointState" in metadata and "std_msgs/msg/String" in metadata
