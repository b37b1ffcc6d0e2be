"""Issue 4: the closed loop over DDS against real rclpy.

sim_node + controller_node processes on a private ROS_DOMAIN_ID, observed and
driven by an rclpy node: the graph, the state stream, impulses, runtime
switching over the parameter service, and rejection of bad input.
"""

from __future__ import annotations

import math
import time

import pytest

from harness import controller_of, diag_status, diag_values, level, wait_until

PERIOD = 1.0 / 30.0


def wait_commands_from(ros, names, timeout=15.0):
    cmds = ros.record("/joint_command")
    ok = wait_until(lambda: set(names) <= {controller_of(m) for m in cmds.msgs()}, timeout)
    assert ok, f"no commands from {set(names) - {controller_of(m) for m in cmds.msgs()}}"
    return cmds


def start_loop(stack, ros, active, controllers, sim_args=()):
    for c in controllers:
        stack.controller(c)
    stack.sim("--active", active, *sim_args)
    states = ros.record("/joint_states")
    cmds = wait_commands_from(ros, controllers)
    assert wait_until(lambda: len(states.msgs()) > 5, 10.0), "no /joint_states"
    # The watchdog must have seen the active controller (fallback ends).
    diags = ros.record("/diagnostics")
    assert wait_until(
        lambda: any(diag_values(d, "watchdog").get("state") == "ok" for d in diags.msgs()), 10.0
    ), "active controller never in charge"
    return states, cmds, diags


def test_graph_lists_nodes_and_typed_topics(stack, ros):
    stack.controller("lqr")
    stack.controller("gains")
    stack.sim("--active", "lqr")
    want_nodes = {"sim", "lqr", "gains"}
    assert wait_until(lambda: want_nodes <= set(ros.node_names()), 15.0), ros.node_names()
    want = {
        "/joint_states": "sensor_msgs/msg/JointState",
        "/joint_command": "sensor_msgs/msg/JointState",
        "/impulse": "geometry_msgs/msg/WrenchStamped",
        "/active_controller": "std_msgs/msg/String",
        "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
        "/clock": "rosgraph_msgs/msg/Clock",
    }
    assert wait_until(lambda: all(t in ros.topics() for t in want), 15.0), ros.topics()
    topics = ros.topics()
    for t, ty in want.items():
        assert topics[t] == [ty], (t, topics[t])
    # The sim's services are in the graph too (`ros2 service list`).
    services = dict(ros.node.get_service_names_and_types())
    assert services.get("/sim/pause") == ["std_srvs/srv/SetBool"], services
    assert services.get("/sim/step") == ["std_srvs/srv/Trigger"]
    assert services.get("/sim/reset") == ["std_srvs/srv/Trigger"]
    # `ros2 param list /sim` works through the standard services.
    params = ros.list_params("/sim")
    for p in ("active_controller", "fallback", "command_timeout_ticks", "rate_hz", "mass_kg"):
        assert p in params, params
    assert ros.get_param("/sim", "active_controller") == "lqr"
    assert "k" in ros.list_params("/gains")
    assert ros.get_param("/gains", "k") == [320.0, 25.0]


def test_joint_states_rate_fields_stamps_and_clock(stack, ros_factory):
    ros = ros_factory()
    timed = ros_factory(name="sim_time_follower", use_sim_time=True)
    clock = timed.record("/clock")
    states, _, _ = start_loop(stack, ros, "gains", ["gains"])
    states.clear()
    time.sleep(3.0)
    snap = states.snapshot()
    rate = (len(snap) - 1) / (snap[-1].t - snap[0].t)
    assert 29.0 <= rate <= 31.0, rate
    stamps = []
    for s in snap:
        m = s.msg
        assert list(m.name) == ["ankle"]
        assert len(m.position) == len(m.velocity) == len(m.effort) == 1
        stamps.append(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)
    # Sim-time stamps on the 1/30 s grid, consecutive (nothing dropped here).
    for a, b in zip(stamps, stamps[1:]):
        assert b - a in (33_333_333, 33_333_334), (a, b)
    # An rclpy node with use_sim_time follows our /clock.
    assert wait_until(lambda: len(clock.msgs()) > 5, 5.0)
    last = clock.msgs()[-1].clock
    now = timed.node.get_clock().now().nanoseconds
    clock_ns = last.sec * 1_000_000_000 + last.nanosec
    assert abs(now - clock_ns) <= 3 * 33_333_334, (now, clock_ns)
    assert now < 10**12, "use_sim_time node is on wall time, not /clock"


def impulse_and_watch(ros, states, torque, seconds):
    states.clear()
    ros.wait_subscribers("/impulse")
    time.sleep(0.5)  # the sim's reader must also have matched our writer
    t0 = time.monotonic()
    ros.impulse((0.0, torque, 0.0))
    time.sleep(seconds)
    return [s for s in states.snapshot() if s.t >= t0]


def test_open_loop_runs_away_to_the_ground(stack, ros):
    states, _, _ = start_loop(stack, ros, "open_loop", ["open_loop"])
    after = impulse_and_watch(ros, states, 1.0, 4.0)
    theta = [s.msg.position[0] for s in after]
    assert max(theta) > 1.2, f"θ never ran away: max {max(theta)}"
    # It rests on the ground near π/2 (the sphere's radius keeps it a bit short).
    assert abs(theta[-1] - math.pi / 2) < 0.25, theta[-1]
    assert all(s.msg.effort[0] == 0.0 for s in after), "open_loop applies zero torque"


@pytest.mark.parametrize("law", ["lqr", "gains"])
def test_feedback_holds_it_up_after_an_impulse(stack, ros, law):
    states, _, _ = start_loop(stack, ros, law, [law])
    after = impulse_and_watch(ros, states, 3.0, 4.0)
    theta = [s.msg.position[0] for s in after]
    peak = max(abs(t) for t in theta)
    assert peak > 1e-3, f"the impulse had no visible effect (peak {peak})"
    t_imp = after[0].t
    settled = [s for s in after if s.t - t_imp > 3.0]
    assert settled, "not enough samples after 3 s"
    assert all(abs(s.msg.position[0]) < 0.01 for s in settled), max(abs(s.msg.position[0]) for s in settled)
    assert any(s.msg.effort[0] != 0.0 for s in after), "no feedback torque was applied"


def commands_by_stamp(cmds):
    out: dict[tuple[str, int], float] = {}
    for m in cmds.msgs():
        key = (controller_of(m), m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)
        out[key] = m.effort[0]
    return out


def test_switch_over_parameter_service_is_bumpless_and_within_one_tick(stack, ros):
    states, cmds, _ = start_loop(stack, ros, "lqr", ["lqr", "gains"])
    active = ros.record("/active_controller")
    ros.wait_subscribers("/impulse")
    time.sleep(0.5)
    ros.impulse((0.0, 3.0, 0.0))
    time.sleep(0.3)  # switch while both laws push hard
    res = ros.set_param("/sim", "active_controller", "gains")
    assert res.successful, res.reason
    t_set = time.monotonic()
    time.sleep(1.5)
    assert ros.get_param("/sim", "active_controller") == "gains"
    assert wait_until(lambda: active.msgs() and active.msgs()[-1].data == "gains", 3.0)

    by = commands_by_stamp(cmds)
    snap = states.snapshot()
    ns = lambda m: m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec  # noqa: E731
    # /joint_states at t_{k+1} carries the torque applied over tick k, which is
    # the active controller's command stamped t_k. Attribute every tick.
    sources = []
    for prev, cur in zip(snap, snap[1:]):
        k = ns(prev.msg)
        eff = cur.msg.effort[0]
        owners = [c for c in ("lqr", "gains") if (c, k) in by and by[(c, k)] == eff]
        if (("lqr", k) in by) and (("gains", k) in by):
            sources.append((k, owners, cur.t, eff, by[("lqr", k)], by[("gains", k)]))
    assert sources, "no tick with commands from both controllers"
    owner_seq = []
    for k, owners, t, eff, lq, gn in sources:
        assert len(owners) >= 1, f"tick {k}: effort {eff} is neither lqr {lq} nor gains {gn}"
        if len(owners) == 1:
            owner_seq.append((k, owners[0], t))
    names = [o for _, o, _ in owner_seq]
    assert "lqr" in names and "gains" in names, names
    first_gains = names.index("gains")
    assert "lqr" not in names[first_gains:], "control went back to lqr"
    # Within one tick of the parameter set returning (+1 tick for the state to arrive).
    k_switch, _, t_switch = owner_seq[first_gains]
    assert t_switch - t_set <= 3 * PERIOD + 0.05, t_switch - t_set
    # Bumpless: the jump at the switch is no larger than the two laws' difference
    # at that state plus lqr's own change over one tick.
    prev = [s for s in sources if s[0] < k_switch][-1]
    at = [s for s in sources if s[0] == k_switch][0]
    jump = abs(at[5] - prev[4])
    bound = abs(at[5] - at[4]) + abs(at[4] - prev[4]) + 1e-9
    assert jump <= bound, (jump, bound)


def test_unknown_controller_is_rejected_with_a_reason(stack, ros):
    start_loop(stack, ros, "lqr", ["lqr"])
    active = ros.record("/active_controller")
    res = ros.set_param("/sim", "active_controller", "no_such_controller")
    assert not res.successful
    assert "no_such_controller" in res.reason and "heard" in res.reason, res.reason
    assert ros.get_param("/sim", "active_controller") == "lqr"
    assert wait_until(lambda: active.msgs(), 5.0)
    assert active.msgs()[-1].data == "lqr"
    # Read-only parameters stay read-only.
    res = ros.set_param("/sim", "rate_hz", 100.0)
    assert not res.successful and "read-only" in res.reason


def test_bad_input_is_rejected_counted_and_the_sim_keeps_ticking(stack, ros):
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState

    states, cmds, diags = start_loop(stack, ros, "gains", ["gains"])
    pub = ros.publisher("/joint_command")
    ros.wait_subscribers("/joint_command", 1)
    time.sleep(0.5)
    latest = states.msgs()[-1].header.stamp

    def bad(**kw):
        m = JointState()
        m.header.frame_id = kw.get("frame", "gains")
        m.header.stamp = latest
        m.name = kw.get("name", ["ankle"])
        m.effort = kw.get("effort", [1.0])
        m.velocity = kw.get("velocity", [])
        return m

    garbage = [
        bad(effort=[float("nan")]),
        bad(effort=[float("inf")]),
        bad(effort=[1e12]),
        bad(effort=[1.0, 2.0]),
        bad(effort=[]),
        bad(name=["hip"]),
        bad(name=[]),
        bad(frame=""),
    ]
    states.clear()
    for _ in range(5):
        for m in garbage:
            pub.publish(m)
    imp = WrenchStamped()
    imp.wrench.torque.y = float("nan")
    ros.wait_subscribers("/impulse")
    time.sleep(0.5)  # the sim's reader must also have matched our new writer
    for _ in range(5):
        ros.publisher("/impulse").publish(imp)
    time.sleep(2.5)

    snap = states.snapshot()
    rate = (len(snap) - 1) / (snap[-1].t - snap[0].t)
    assert 28.0 <= rate <= 32.0, rate
    for s in snap:
        assert all(math.isfinite(x) for x in (*s.msg.position, *s.msg.velocity, *s.msg.effort))
        assert abs(s.msg.effort[0]) < 1e3
        assert abs(s.msg.position[0]) < 0.01, "bad input moved the pendulum"
    d = diags.msgs()[-1]
    c = diag_values(d, "commands")
    assert int(c["rejected_command_non_finite"]) >= 10, c
    assert int(c["rejected_command_out_of_range"]) >= 5, c
    assert int(c["rejected_command_bad_length"]) >= 15, c
    assert int(c["rejected_command_wrong_joint"]) >= 5, c
    assert int(c["rejected_command_no_source"]) >= 5, c
    assert int(diag_values(d, "impulses")["rejected_impulse_non_finite"]) >= 5
    assert level(diag_status(d, "watchdog")) == 0, "the active controller stayed in charge"
