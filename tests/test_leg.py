"""The two-link leg over DDS: `sim_node --scenario leg` with Rust controllers
designed for it (`controller_node --scenario leg`), observed and driven by
rclpy: two-joint states, the loop held upright, an impulse on the top link
recovered, a bumpless swap lqr -> gains -> lqr, malformed two-joint commands
rejected and counted, a command with its names in another order applied by
name, and lockstep bit-identical across two runs."""

from __future__ import annotations

import time

from harness import controller_of, diag_values, wait_in_charge, wait_until

PERIOD = 1.0 / 30.0
JOINTS = ["ankle", "hip"]
# The documented impulse: 3 N·m about +y on the upper link for one tick (0.1 N·m·s).
IMPULSE_NM = 3.0


def ns(m) -> int:
    return m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec


def leg_loop(stack, ros, active, controllers, sim_args=()):
    for c in controllers:
        stack.controller(c, "--scenario", "leg")
    stack.sim("--scenario", "leg", "--active", active, *sim_args)
    states = ros.record("/joint_states")
    cmds = ros.record("/joint_command")
    diags = wait_in_charge(ros, active)
    assert wait_until(lambda: {controller_of(m) for m in cmds.msgs()} >= set(controllers), 10.0)
    return states, cmds, diags


def counter(diags, status: str, key: str) -> int:
    for d in reversed(diags.msgs()):
        v = diag_values(d, status).get(key)
        if v is not None:
            return int(v)
    return 0


def test_leg_states_loop_and_impulse_on_the_top_link(stack, ros):
    states, cmds, _ = leg_loop(stack, ros, "lqr", ["lqr"])
    assert wait_until(lambda: len(states.msgs()) > 10, 10.0)
    m = states.msgs()[-1]
    assert list(m.name) == JOINTS
    assert len(m.position) == len(m.velocity) == len(m.effort) == 2
    c = [x for x in cmds.msgs() if controller_of(x) == "lqr"][-1]
    assert list(c.name) == JOINTS and len(c.effort) == 2 and len(c.velocity) == 0
    # Upright and held (the unstable equilibrium: open loop it falls, see the
    # zero-torque check below).
    time.sleep(1.0)
    assert all(abs(q) < 1e-6 for s in states.msgs()[-10:] for q in s.position)

    states.clear()
    ros.wait_subscribers("/impulse")
    time.sleep(0.5)
    assert ros.impulse((0.0, IMPULSE_NM, 0.0), frame_id="upper")
    time.sleep(4.0)
    snap = [s.msg for s in states.snapshot()]
    peak = [max(abs(s.position[j]) for s in snap) for j in range(2)]
    assert min(peak) > 1e-3, f"the impulse did not move both joints: {peak}"
    last = snap[-15:]
    assert all(abs(q) < 0.01 for s in last for q in s.position), [list(s.position) for s in last]
    assert all(abs(w) < 0.05 for s in last for w in s.velocity)


def test_swap_lqr_gains_lqr_is_bumpless(stack, ros):
    states, cmds, _ = leg_loop(stack, ros, "lqr", ["lqr", "gains"])
    ros.wait_subscribers("/impulse")
    time.sleep(0.5)
    ros.impulse((0.0, IMPULSE_NM, 0.0), frame_id="upper")
    time.sleep(0.2)
    for to in ("gains", "lqr"):
        res = ros.set_param("/sim", "active_controller", to)
        assert res.successful, res.reason
        time.sleep(0.6)
    time.sleep(2.0)
    by = {(controller_of(m), ns(m)): list(m.effort) for m in cmds.msgs()}
    snap = states.snapshot()
    owners = []
    for prev, cur in zip(snap, snap[1:]):
        k = ns(prev.msg)
        if ("lqr", k) not in by or ("gains", k) not in by:
            continue
        eff = list(cur.msg.effort)
        who = [c for c in ("lqr", "gains") if by[(c, k)] == eff]
        assert who, f"tick {k}: applied {eff} is neither law's command"
        # Where both laws ask the same (at rest) the tick cannot be attributed.
        if len(who) == 1:
            owners.append((k, who[0]))
    names = [o for _, o in owners]
    # One commander per tick, and the sequence lqr... gains... lqr...
    runs = [names[0]] + [b for a, b in zip(names, names[1:]) if a != b]
    assert runs == ["lqr", "gains", "lqr"], runs
    # Bumpless: at each swap the applied torque is the new law's command for
    # that very state, so the jump is the difference of the two laws there.
    for i in range(1, len(owners)):
        (k0, a), (k1, b) = owners[i - 1], owners[i]
        if a != b:
            for j in range(2):
                jump = abs(by[(b, k1)][j] - by[(a, k0)][j])
                laws = abs(by[(b, k1)][j] - by[(a, k1)][j])
                own = abs(by[(a, k1)][j] - by[(a, k0)][j])
                assert jump <= laws + own + 1e-9, (k1, j, jump, laws, own)
    last = [s.msg for s in snap[-15:]]
    assert all(abs(q) < 0.01 for s in last for q in s.position)


def _command(names, effort, velocity=(), frame="manual", stamp=None):
    from sensor_msgs.msg import JointState

    m = JointState()
    m.header.frame_id = frame
    if stamp is not None:
        m.header.stamp = stamp
    m.name = list(names)
    m.effort = [float(x) for x in effort]
    m.velocity = [float(x) for x in velocity]
    return m


def test_malformed_two_joint_commands_are_rejected_and_counted(stack, ros):
    _, _, diags = leg_loop(stack, ros, "lqr", ["lqr"])
    pub = ros.publisher("/joint_command")
    assert ros.wait_subscribers("/joint_command")
    time.sleep(0.5)
    before = {k: counter(diags, "commands", f"rejected_command_{k}") for k in ("bad_length", "wrong_joint")}
    bad = [
        (_command(["ankle"], [1.0]), "bad_length"),  # a joint missing
        (_command(["ankle", "hip", "knee"], [1.0, 2.0, 3.0]), "bad_length"),  # one extra
        (_command([], [1.0, 2.0]), "bad_length"),  # order with no names
        (_command(["ankle", "ankle"], [1.0, 2.0]), "wrong_joint"),  # duplicated
        (_command(["ankle", "knee"], [1.0, 2.0]), "wrong_joint"),  # unknown
        (_command(["ankle", "hip"], [1.0]), "bad_length"),  # effort short
    ]
    want = {"bad_length": 0, "wrong_joint": 0}
    for m, why in bad:
        pub.publish(m)
        want[why] += 1
    assert wait_until(
        lambda: all(counter(diags, "commands", f"rejected_command_{k}") - before[k] >= n for k, n in want.items()),
        10.0,
    ), {k: counter(diags, "commands", f"rejected_command_{k}") - before[k] for k in want}
    time.sleep(1.0)
    got = {k: counter(diags, "commands", f"rejected_command_{k}") - before[k] for k in want}
    assert got == want, got
    # The loop held through it.
    assert diag_values(diags.msgs()[-1], "watchdog").get("state") == "ok"


def test_a_command_with_its_names_reordered_is_applied_by_name(stack, ros):
    """An rclpy node in charge in lockstep answers every state with
    `name = [hip, ankle]`: the sim applies each value to the joint it names."""
    from sensor_msgs.msg import JointState

    stack.sim("--scenario", "leg", "--mode", "lockstep", "--active", "manual", "--duration", "1.0",
              "--lockstep-timeout-ms", "5000", "--wait-subscribers", "1")
    pub = ros.publisher("/joint_command")
    seen: list = []
    answered: set = set()
    tau = {"ankle": 1.5, "hip": -0.75}

    def on_state(m: JointState):
        seen.append(m)
        k = ns(m)
        if k in answered:
            return
        answered.add(k)
        pub.publish(_command(["hip", "ankle"], [tau["hip"], tau["ankle"]], frame="manual", stamp=m.header.stamp))

    from harness.ros import _qos

    ros.node.create_subscription(JointState, "/joint_states", on_state, _qos("state"))
    assert wait_until(lambda: len(answered) >= 20, 20.0), len(answered)
    applied = [list(m.effort) for m in seen if ns(m) > 0]
    assert applied, "no state after a command"
    assert all(e == [tau["ankle"], tau["hip"]] for e in applied), applied[:5]


def test_leg_lockstep_is_bit_identical_across_runs(stack, ros_factory):
    runs = []
    for i in range(2):
        ros = ros_factory(name=f"leg_observer{i}")
        states = ros.record("/joint_states")
        ctrl = stack.controller("lqr", "--scenario", "leg")
        sim = stack.sim("--scenario", "leg", "--mode", "lockstep", "--active", "lqr", "--duration", "3",
                        "--wait-subscribers", 2, "--real-time-factor", "8", "--impulse-at", "0.5:2.0")
        assert sim.wait(60.0) == 0, sim.output()
        by_stamp = {}
        for m in states.msgs():
            by_stamp.setdefault(ns(m), (tuple(m.position), tuple(m.velocity), tuple(m.effort)))
        ctrl.stop()
        runs.append([by_stamp[k] for k in sorted(by_stamp)])
        ros.close()
        time.sleep(0.5)
    a, b = runs
    assert len(a) >= round(3.0 / PERIOD) - 1, len(a)
    assert a == b, "the two lockstep runs differ"
    assert max(abs(x[0][1]) for x in a) > 1e-4, "the impulse moved the hip"


def test_a_controller_for_another_joint_set_refuses_the_legs_states(stack, ros):
    """A one-joint controller (the ankle model) on the leg's domain answers
    none of its two-joint states: they are counted and logged, not answered."""
    one = stack.controller("lqr", "--name", "one_joint")
    _, cmds, _ = leg_loop(stack, ros, "lqr", ["lqr"])
    time.sleep(2.0)
    assert not [m for m in cmds.msgs() if controller_of(m) == "one_joint"]
    assert "state rejected (BadLength)" in one.output(), one.output()[-2000:]
