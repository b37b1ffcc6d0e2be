"""The DDS transport under hostile conditions: stopped processes, large service replies.

* A node stopped and continued (SIGSTOP/SIGCONT, as a debugger or a suspend does) talks
  again at once: a controller stopped 50 ms answers states again and holds the pendulum;
  the sim stopped 1 s publishes `/joint_states` again; `record` stopped 0.1 s records what
  is published afterwards. (The continued process's threads wake from `epoll_wait` with
  EINTR, which must be waited through, not taken as the end of the event loop.)
* A `/joint_command` reader that stops acknowledging (stopped, then killed) fills the
  controller's reliable window: its commands are dropped and counted, never waited for
  (the controller answers on its DDS receive thread), and it answers again once the
  reader acknowledges again or is gone.
* Service replies larger than one datagram (DATA_FRAG on the wire) reach an rclpy client,
  and the same client keeps getting replies afterwards.
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

from harness import Ros, Stack, diag_values, wait_until

RATE = 30.0


def cmd_counts(diag) -> dict:
    m = diag.msgs()
    return diag_values(m[-1], "commands") if m else {}


def watchdog(diag) -> dict:
    m = diag.msgs()
    return diag_values(m[-1], "watchdog") if m else {}


def heard(diag, name: str) -> int:
    return int(cmd_counts(diag).get(f"heard_{name}", 0))


def stop_for(proc, seconds: float) -> float:
    """SIGSTOP `proc`, SIGCONT it `seconds` later; returns the monotonic time of the SIGCONT."""
    proc.signal(signal.SIGSTOP)
    time.sleep(seconds)
    proc.signal(signal.SIGCONT)
    return time.monotonic()


# -- SIGSTOP / SIGCONT ----------------------------------------------------------------


def test_controller_stopped_50ms_answers_again_and_holds_the_pendulum(stack: Stack, ros: Ros):
    stack.sim("--active", "lqr", "--initial-angle-rad", "0.1")
    lqr = stack.controller("lqr")
    diag = ros.record("/diagnostics")
    js = ros.record("/joint_states")
    assert wait_until(lambda: heard(diag, "lqr") > 20, 30), f"loop did not start: {cmd_counts(diag)}"

    t_cont = stop_for(lqr, 0.05)
    h_cont = heard(diag, "lqr")
    # 30 Hz: 60 more answers is 2 s of states answered after the stop.
    assert wait_until(lambda: heard(diag, "lqr") >= h_cont + 60, 15), (
        f"lqr answered no states after SIGCONT: heard {h_cont} -> {heard(diag, 'lqr')}")
    assert lqr.alive()

    # In charge (again, if the stop cost it the job) and holding the pendulum.
    w = watchdog(diag)
    if w.get("state") != "ok" or w.get("active_controller") != "lqr":
        res = ros.set_param("sim", "active_controller", "lqr")
        assert res.successful, res.reason
    t_check = time.monotonic()
    assert wait_until(lambda: time.monotonic() > t_check + 3.0, 5)
    w = watchdog(diag)
    assert w.get("state") == "ok" and w.get("active_controller") == "lqr", w
    late = [s.msg for s in js.snapshot() if s.t > t_check + 1.0]
    assert len(late) > 0.5 * RATE, f"{len(late)} states in the last 2 s"
    assert max(abs(m.position[0]) for m in late) < 0.05, [m.position[0] for m in late[-5:]]
    assert t_cont < t_check


def test_sim_stopped_1s_publishes_joint_states_again(stack: Stack, ros: Ros):
    sim = stack.sim()
    js = ros.record("/joint_states")
    assert wait_until(lambda: len(js.msgs()) > 20, 30), "no /joint_states from the sim"

    t_cont = stop_for(sim, 1.0)
    assert wait_until(lambda: sum(1 for s in js.snapshot() if s.t > t_cont) > 2 * RATE, 15), (
        f"{sum(1 for s in js.snapshot() if s.t > t_cont)} /joint_states after SIGCONT")
    assert sim.alive()


def read_bag(bag: Path) -> dict[str, list]:
    from rosbags.highlevel import AnyReader

    out: dict[str, list] = {}
    with AnyReader([bag]) as reader:
        for conn, _t, raw in reader.messages():
            out.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return out


def test_record_stopped_100ms_records_what_is_published_afterwards(stack: Stack, ros: Ros, tmp_path):
    from sensor_msgs.msg import JointState

    bag = tmp_path / "bag"
    rec = stack.start("record", "record", "-o", bag, "/joint_states")
    assert wait_until(lambda: "RECORDING" in rec.output(), 15), rec.output()
    assert ros.wait_subscribers("/joint_states", 1, 15), "record's reader not matched"
    pub = ros.publisher("/joint_states")

    def publish(marks):
        for i in marks:
            m = JointState(name=["ankle"], position=[float(i)], velocity=[0.0], effort=[0.0])
            pub.publish(m)
            time.sleep(0.02)

    publish(range(10))
    time.sleep(0.5)
    stop_for(rec, 0.1)
    time.sleep(0.2)
    after = list(range(1000, 1040))
    publish(after)
    time.sleep(1.5)  # a reliable resend, if any, has come and gone
    rec.signal(signal.SIGINT)
    assert rec.wait(10) == 0, rec.output()[-2000:]

    got = {int(m.position[0]) for m in read_bag(bag).get("/joint_states", [])}
    missing = [i for i in after if i not in got]
    assert not missing, f"{len(missing)} of {len(after)} messages published after SIGCONT not recorded"


def test_a_command_reader_that_stops_acknowledging_costs_commands_not_the_controller(
        stack: Stack, ros: Ros, tmp_path):
    # At 1 kHz a reader that acknowledges nothing fills RustDDS's reliable window (8192
    # samples) in ~8 s; its 12 s lease keeps it matched through a 10 s stop.
    stack.sim("--active", "lqr", "--rate-hz", "1000")
    lqr = stack.controller("lqr", "--rate-hz", "1000")
    diag = ros.record("/diagnostics")
    rec = stack.start("record", "record", "-o", tmp_path / "bag", "/joint_command",
                      env={"STACK_DDS_LEASE_S": "12"})
    assert wait_until(lambda: "RECORDING" in rec.output(), 15), rec.output()
    assert wait_until(lambda: heard(diag, "lqr") > 500, 30), f"loop did not start: {cmd_counts(diag)}"
    time.sleep(1.0)  # record's reader matched and acknowledging

    # Stopped 10 s, within its lease: it acknowledges nothing, the window fills.
    stop_for(rec, 10.0)
    assert wait_until(lambda: "window is full" in lqr.output(), 5), lqr.output()[-2000:]
    h_cont = heard(diag, "lqr")
    assert wait_until(lambda: heard(diag, "lqr") >= h_cont + 1000, 20), (
        f"lqr answered nothing after the reader acknowledged again: {h_cont} -> {heard(diag, 'lqr')}")

    # Stopped until the window is full again, then gone: answered again once its lease
    # expired.
    n_full = lqr.output().count("window is full")
    rec.signal(signal.SIGSTOP)
    assert wait_until(lambda: lqr.output().count("window is full") > n_full, 15), lqr.output()[-2000:]
    rec.signal(signal.SIGKILL)
    h_kill = heard(diag, "lqr")
    assert wait_until(lambda: heard(diag, "lqr") >= h_kill + 1000, 30), (
        f"lqr answered nothing after the stalled reader disappeared: {h_kill} -> {heard(diag, 'lqr')}")

    assert lqr.alive()
    lqr.signal(signal.SIGINT)
    assert lqr.wait(10) == 0, lqr.output()[-2000:]
    stopped = [ln for ln in lqr.output().splitlines() if "stopped:" in ln]
    assert stopped, lqr.output()[-2000:]
    dropped = int(stopped[-1].split(" commands dropped on a full writer")[0].rsplit(" ", 1)[-1])
    assert dropped > 0, stopped[-1]


# -- large service replies -------------------------------------------------------------


def reply_size(response) -> int:
    from rclpy.serialization import serialize_message

    return len(serialize_message(response))


def test_large_service_replies_arrive_and_the_client_keeps_getting_replies(stack: Stack, ros: Ros):
    stack.sim()
    names = ros.list_params("sim")
    assert len(names) > 10, names

    # Every parameter described: one reply of ~1.7 kB (more than one datagram's DATA).
    desc = ros.call("/sim/describe_parameters", "rcl_interfaces/srv/DescribeParameters", names=names)
    assert [d.name for d in desc.descriptors] == names
    assert reply_size(desc) > 1452, reply_size(desc)

    # A get_parameters reply over 8 kB (each value once per name asked for).
    many = names * 10
    got = ros.call("/sim/get_parameters", "rcl_interfaces/srv/GetParameters", names=many)
    assert len(got.values) == len(many)
    assert reply_size(got) > 8000, reply_size(got)

    # The same clients keep getting replies, small and large.
    for _ in range(3):
        small = ros.call("/sim/get_parameters", "rcl_interfaces/srv/GetParameters", names=["mode"])
        assert len(small.values) == 1 and small.values[0].string_value
        again = ros.call("/sim/describe_parameters", "rcl_interfaces/srv/DescribeParameters", names=names)
        assert len(again.descriptors) == len(names)
    big_again = ros.call("/sim/get_parameters", "rcl_interfaces/srv/GetParameters", names=many)
    assert [v.type for v in big_again.values] == [v.type for v in got.values]
