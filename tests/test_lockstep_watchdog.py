"""Issue 5: lockstep mode, the command watchdog (stale / lost / fallback /
failover / recovery) in both modes, the pause / step / reset services, and
controllers that misbehave on the wire."""

from __future__ import annotations

import math
import signal
import time

import pytest

from harness import controller_of, diag_status, diag_values, level, stamp_s, wait_in_charge, wait_until

PERIOD = 1.0 / 30.0


def ns(m) -> int:
    return m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec


def lockstep_run(stack, ros, law="gains", duration=5.0, extra=()):
    """One lockstep run; returns (the /joint_states sequence by stamp, wall s)."""
    states = ros.record("/joint_states")
    ctrl = stack.controller(law)
    t0 = time.monotonic()
    sim = stack.sim("--mode", "lockstep", "--active", law, "--duration", duration, "--wait-subscribers", 2,
                    "--impulse-at", "0.5:2.0", *extra)
    rc = sim.wait(60.0)
    wall = time.monotonic() - t0
    assert rc == 0, f"sim exited {rc}\n{sim.output()}"
    # The sim republishes a state while waiting (same stamp, same content):
    # keep one per stamp, and check the duplicates really are identical.
    by_stamp: dict[int, tuple] = {}
    for m in states.msgs():
        key = (tuple(m.position), tuple(m.velocity), tuple(m.effort))
        assert by_stamp.setdefault(ns(m), key) == key, "a republished state differs"
    ctrl.stop()
    return [by_stamp[k] for k in sorted(by_stamp)], sorted(by_stamp), wall


def test_lockstep_is_bit_identical_across_runs(stack, ros_factory):
    # Paced at 8x real time so that the rclpy observer sees every state (a
    # keep-last-10 reliable writer outruns a Python reader when unpaced).
    runs = []
    for i in range(2):
        ros = ros_factory(name=f"observer{i}")
        seq, stamps, _ = lockstep_run(stack, ros, duration=4.0, extra=("--real-time-factor", "8"))
        runs.append((seq, stamps))
        ros.close()
        time.sleep(0.5)
    (a, sa), (b, sb) = runs
    n_expected = round(4.0 / PERIOD)
    assert len(sa) >= n_expected - 1, (len(sa), n_expected)
    assert sa == sb, "different stamps"
    assert a == b, "the two lockstep runs differ"
    # The impulse at t = 0.5 s moved it (the run is not trivially zero).
    assert max(abs(x[0][0]) for x in a) > 1e-4
    # Sim time advances by exactly one period per tick.
    for x, y in zip(sa, sa[1:]):
        assert y - x in (33_333_333, 33_333_334)


def test_unpaced_lockstep_is_faster_than_real_time(stack):
    stack.controller("gains")
    t0 = time.monotonic()
    sim = stack.sim("--mode", "lockstep", "--active", "gains", "--duration", "4", "--wait-subscribers", "1")
    assert sim.wait(30.0) == 0, sim.output()
    wall = time.monotonic() - t0
    # >= 3 s of sim time in < 3 s of wall time, discovery and start-up included.
    assert wall < 3.0, wall
    assert "sim stopped after 120 ticks" in sim.output(), sim.output()


def test_lockstep_fails_clearly_when_the_active_controller_never_answers(stack):
    sim = stack.sim("--mode", "lockstep", "--active", "nobody", "--start-timeout-s", "1.5")
    rc = sim.wait(20.0)
    assert rc not in (0, None), sim.output()
    assert "nobody" in sim.output() and "did not answer" in sim.output()


@pytest.mark.parametrize("mode", ["realtime", "lockstep"])
def test_killing_the_active_controller_applies_the_fallback(stack, ros, mode):
    extra = ["--mode", "lockstep", "--real-time-factor", "1", "--lockstep-timeout-ms", "200"] if mode == "lockstep" else []
    lqr = stack.controller("lqr")
    stack.sim("--active", "lqr", "--command-timeout-ticks", "3", *extra)
    states = ros.record("/joint_states")
    cmds = ros.record("/joint_command")
    diags = wait_in_charge(ros, "lqr")
    ros.wait_subscribers("/impulse")
    time.sleep(0.3)
    ros.impulse((0.0, 2.0, 0.0))  # non-zero torques, so held vs fallback is visible
    time.sleep(0.3)
    lqr.kill()
    t_kill = time.monotonic()
    assert wait_until(
        lambda: any(level(diag_status(d, "watchdog")) == 2 for d in diags.msgs()), 10.0
    ), "no ERROR diagnostics after the kill"
    err = [d for d in diags.msgs() if level(diag_status(d, "watchdog")) == 2][0]
    st = diag_status(err, "watchdog")
    assert "lqr" in st.message and diag_values(err, "watchdog")["lost_controller"] == "lqr"
    time.sleep(0.5)
    # Attribute the torques: last fresh lqr command, then held (same value),
    # then the zero-torque fallback within command_timeout_ticks + 1 ticks.
    lqr_cmds = {ns(m): m.effort[0] for m in cmds.msgs() if controller_of(m) == "lqr"}
    seq = sorted({ns(m): m for m in states.msgs()}.items())
    last_fresh = max(k for k in lqr_cmds)
    after = [(k, m.effort[0]) for k, m in seq if k > last_fresh]
    assert after, "no states after the last lqr command"
    first_zero = next(i for i, (_, e) in enumerate(after) if e == 0.0)
    held = after[:first_zero]
    assert all(e == lqr_cmds[last_fresh] for _, e in held[1:]), held
    assert first_zero <= 3 + 1, f"fallback after {first_zero} ticks"
    assert all(e == 0.0 for _, e in after[first_zero:])
    assert time.monotonic() - t_kill < 10.0


def test_failover_keeps_the_pendulum_up_and_restart_resumes(stack, ros):
    lqr = stack.controller("lqr")
    stack.controller("gains")
    stack.sim("--active", "lqr", "--failover", "gains")
    states = ros.record("/joint_states")
    active = ros.record("/active_controller")
    wait_in_charge(ros, "lqr")
    assert wait_until(lambda: {controller_of(m) for m in ros.record("/joint_command").msgs()} >= {"lqr", "gains"}, 10.0)
    ros.wait_subscribers("/impulse")
    time.sleep(0.3)
    ros.impulse((0.0, 2.0, 0.0))
    time.sleep(0.2)
    lqr.kill()
    assert wait_until(lambda: active.msgs() and active.msgs()[-1].data == "gains", 5.0), [a.data for a in active.msgs()]
    assert ros.get_param("/sim", "active_controller") == "gains"
    time.sleep(3.0)
    theta = [m.position[0] for m in states.msgs()[-30:]]
    assert max(abs(t) for t in theta) < 0.01, "the standby did not hold it up"
    # Restart lqr: it is heard again and can be made active again.
    stack.controller("lqr")
    assert wait_until(lambda: ros.set_param("/sim", "active_controller", "lqr").successful, 15.0, interval=0.5)
    wait_in_charge(ros, "lqr")
    assert wait_until(lambda: active.msgs()[-1].data == "lqr", 5.0)


def test_restarted_controller_resumes_without_a_switch(stack, ros):
    gains = stack.controller("gains")
    stack.sim("--active", "gains")
    diags = wait_in_charge(ros, "gains")
    gains.kill()
    assert wait_until(lambda: diag_values(diags.msgs()[-1], "watchdog").get("state") == "lost", 10.0)
    stack.controller("gains")
    assert wait_until(lambda: diag_values(diags.msgs()[-1], "watchdog").get("state") == "ok", 15.0)
    assert diag_values(diags.msgs()[-1], "watchdog")["active_controller"] == "gains"


def test_pause_step_reset_services(stack, ros):
    stack.controller("gains")
    stack.sim("--active", "gains")
    states = ros.record("/joint_states")
    wait_in_charge(ros, "gains")
    r = ros.call("/sim/pause", "std_srvs/srv/SetBool", data=True)
    assert r.success, r.message
    time.sleep(0.3)
    n = len(states.msgs())
    last = states.msgs()[-1]
    time.sleep(0.7)
    assert len(states.msgs()) == n, "states kept coming while paused"
    r = ros.call("/sim/step", "std_srvs/srv/Trigger")
    assert r.success, r.message
    assert wait_until(lambda: len(states.msgs()) == n + 1, 3.0), len(states.msgs()) - n
    stepped = states.msgs()[-1]
    assert ns(stepped) - ns(last) in (33_333_333, 33_333_334)
    assert f"{stamp_s(stepped):.6f}" in r.message, (r.message, stamp_s(stepped))
    time.sleep(0.5)
    assert len(states.msgs()) == n + 1, "step published more than one tick"
    # Reset while paused: controllers keep running; the next state is t = 0.
    r = ros.call("/sim/reset", "std_srvs/srv/Trigger")
    assert r.success, r.message
    r = ros.call("/sim/step", "std_srvs/srv/Trigger")
    assert r.success
    assert wait_until(lambda: len(states.msgs()) >= n + 2, 3.0)
    assert ns(states.msgs()[n + 1]) == 0, "first state after reset is not t = 0"
    assert [ns(m) for m in states.msgs()[n + 1:]].count(0) == 1, "t = 0 published more than once"
    r = ros.call("/sim/pause", "std_srvs/srv/SetBool", data=False)
    assert r.success
    assert wait_until(lambda: len(states.msgs()) > n + 20, 3.0), "did not resume"
    # Step while running is refused with a reason, not executed.
    r = ros.call("/sim/step", "std_srvs/srv/Trigger")
    assert not r.success and "paused" in r.message


def test_wrong_stamps_and_command_floods_do_not_stall_the_sim(stack, ros):
    from sensor_msgs.msg import JointState

    stack.controller("gains")
    stack.sim("--active", "gains")
    states = ros.record("/joint_states")
    diags = wait_in_charge(ros, "gains")
    pub = ros.publisher("/joint_command")
    ros.wait_subscribers("/joint_command")
    time.sleep(0.3)
    states.clear()
    t_end = time.monotonic() + 2.0
    sent = 0
    while time.monotonic() < t_end:
        m = JointState()
        m.header.frame_id = "gains"  # impersonates the active controller
        m.header.stamp.sec = 999
        m.name = ["ankle"]
        m.effort = [50.0]
        for _ in range(200):
            pub.publish(m)
            sent += 1
        time.sleep(0.005)
    time.sleep(0.5)
    snap = states.snapshot()
    rate = (len(snap) - 1) / (snap[-1].t - snap[0].t)
    assert 25.0 <= rate <= 35.0, f"rate {rate} under a flood of {sent} commands"
    assert all(abs(s.msg.effort[0]) < 1.0 for s in snap), "a wrong-stamp command was applied"
    assert all(abs(s.msg.position[0]) < 0.01 for s in snap)
    c = diag_values(diags.msgs()[-1], "commands")
    assert int(c["rejected_command_wrong_stamp"]) > 100, c
