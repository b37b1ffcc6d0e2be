"""Careless and hostile use of the sim's inputs.

- Two sims on one domain by mistake: each names its instance in its states'
  frame_id, a controller follows one instance and echoes it, a sim applies
  no command answering the other's state, and both report ERROR.
- A huge /joint_command (10^6 names, or a 10 MB frame_id) is refused by DDS
  on its first fragment (`too_large`), one under the sample limit but over
  the decoding bounds (40,000 names, a 500 kB frame_id) by the bounded
  decoder; neither stalls the tick: 0 overruns, 0 losses of the active
  controller.
- A flood of commands with the active controller's name and wrong stamps:
  the active controller's in-time command still wins every tick.
- An /impulse with a huge or a long frame_id is refused and counted, not applied.
"""

from __future__ import annotations

import csv
import time

import pytest

from harness import Stack, alarm_deadline, diag_status, diag_values, level, stamp_s, wait_until
from harness import fuzzwire as fw
from harness import free_domain, release_domain


@pytest.fixture
def stack(request, require_bins):
    """The conftest's `stack`, on a domain no other session on this host is
    using right now."""
    d = free_domain()
    s = Stack(domain=d)
    yield s
    s.close()
    release_domain(d)
    rep = getattr(request.node, "rep_call", None)
    if rep is not None and rep.failed:
        print(f"\n--- logs of the stack (ROS_DOMAIN_ID={s.domain}) ---\n{s.logs()[-20000:]}")


@pytest.fixture(autouse=True)
def _deadline(request):
    yield from alarm_deadline(request, 240)


def last_diag(rec, node: str = "sim"):
    """The last /diagnostics array of the sim named `node`."""
    for m in reversed(rec.msgs()):
        if any(st.name.startswith(f"{node}: ") for st in m.status):
            return m
    return None


def values(rec, suffix: str, node: str = "sim") -> dict:
    d = last_diag(rec, node)
    return diag_values(d, f"{node}: {suffix}") if d is not None else {}


def loop_started(diag, node: str = "sim", n: int = 30) -> bool:
    return int(values(diag, "commands", node).get("heard_lqr", 0)) > n


def reliable(depth: int):
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)


def law_or_fallback(k, prev, cur) -> str | None:
    """Where the torque in state `cur` came from, given the sim's own
    previous state `prev`: lqr's law on `prev`, held, or the zero fallback;
    None if from nowhere (e.g. a command answering another sim's state)."""
    e = cur.effort[0]
    if fw.law_matches(k, prev.position[0], prev.velocity[0], e):
        return "lqr"
    if e == prev.effort[0]:
        return "held"
    if e == 0.0:
        return "zero"
    return None


@pytest.mark.timeout(120)
@pytest.mark.parametrize("names", [("sim", "sim"), ("sima", "simb")], ids=["same_name", "different_names"])
def test_two_sims_on_one_domain_never_apply_each_others_commands(stack, ros_factory, names):
    lqr = stack.controller("lqr")
    ros = ros_factory(name="observer")
    js = ros.record("/joint_states")
    diag = ros.record("/diagnostics")
    assert wait_until(lambda: "/lqr" in [f"/{n}" for n in ros.node_names()], 20), ros.node_names()
    # Started within one tick of each other: their stamps coincide.
    a = stack.sim("--node-name", names[0], "--active", "lqr", "--initial-angle-rad", "0.05", name="sim_a")
    b = stack.sim("--node-name", names[1], "--active", "lqr", "--initial-angle-rad", "-0.08", name="sim_b")
    time.sleep(8.0)
    assert a.alive() and b.alive() and lqr.alive(), stack.logs()[-4000:]

    by_instance: dict[str, list] = {}
    for m in js.msgs():
        by_instance.setdefault(m.header.frame_id, []).append(m)
    assert len(by_instance) == 2 and "" not in by_instance, (
        f"states do not name two sim instances: {sorted(by_instance)[:4]}")
    for inst in by_instance:
        node, _, hexpart = inst.partition("#")
        assert node in names and len(hexpart) == 8 and int(hexpart, 16) >= 0, inst

    k = fw.gain_from_log(lqr.output())
    assert k, lqr.output()[:500]
    answered = {}
    for inst, seq in by_instance.items():
        seq.sort(key=stamp_s)
        sources = {"lqr": 0, "held": 0, "zero": 0}
        foreign = []
        for prev, cur in zip(seq, seq[1:]):
            if stamp_s(cur) <= stamp_s(prev):
                continue  # a republished or reordered state, not a tick
            src = law_or_fallback(k, prev, cur)
            if src is None:
                foreign.append((stamp_s(cur), cur.effort[0]))
            else:
                sources[src] += 1
        print(f"{inst}: torque sources {sources}")
        assert not foreign, f"{inst} applied torques its own states do not explain: {foreign[:10]}"
        answered[inst] = sources["lqr"]
    # lqr follows exactly one of them and keeps it up.
    assert sorted(v > 30 for v in answered.values()) == [False, True], answered

    # Each sim says at ERROR that another sim shares the domain.
    def errors_for(inst):
        for m in diag.msgs():
            for st in m.status:
                vals = {kv.key: kv.value for kv in st.values}
                if vals.get("instance") == inst and level(st) == 2:
                    return True
        return False

    assert wait_until(lambda: all(errors_for(i) for i in by_instance), 5), (
        [[(st.name, level(st), st.message) for st in m.status if st.name.endswith("instance")] for m in diag.msgs()[-4:]])
    for p in (a, b):
        assert "another sim on this domain" in p.output(), p.output()[-2000:]
        assert p.output().count("another sim on this domain") == 1, "logged once per episode"
    assert "refusing states of instance" in lqr.output()


def tick_rows(path) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


@pytest.mark.timeout(120)
def test_a_huge_command_does_not_stall_the_tick(stack, ros_factory, tmp_path):
    log = tmp_path / "ticks.csv"
    sim = stack.sim("--active", "lqr", "--initial-angle-rad", "0.05", "--duration", "16", "--latency-log", log)
    stack.controller("lqr")
    ros = ros_factory(name="hostile")
    diag = ros.record("/diagnostics")
    assert wait_until(lambda: loop_started(diag), 30), "closed loop did not start"
    from sensor_msgs.msg import JointState

    pub = ros.node.create_publisher(JointState, "/joint_command", reliable(10))
    assert wait_until(lambda: pub.get_subscription_count() >= 1, 10)
    time.sleep(0.5)
    c0, l0 = values(diag, "commands"), values(diag, "loop")

    def command(frame_id: str, joints: int) -> JointState:
        m = JointState()
        m.header.frame_id = frame_id
        m.name = ["ankle"] * joints
        m.effort = [0.0] * joints
        return m

    # Over msgs::MAX_SAMPLE_BYTES (1 MiB): ~20 MB and 10 MB.
    huge_names, huge_frame = command("lqr", 1_000_000), command("x" * 10_000_000, 1)
    # Under it, over the decoding bounds (64 elements, 256-byte strings).
    long_names, long_frame = command("lqr", 40_000), command("x" * 500_000, 1)
    for m in (huge_names, long_names, huge_frame, long_frame, huge_names, huge_frame, huge_names):
        pub.publish(m)
        time.sleep(1.0)
    assert wait_until(lambda: not sim.alive(), 30), "sim did not finish its --duration"
    assert sim.proc.returncode == 0, sim.output()[-3000:]

    c1 = values(diag, "commands")
    got = {r: int(c1[f"rejected_command_{r}"]) - int(c0[f"rejected_command_{r}"])
           for r in ("too_large", "bad_length", "no_source")}
    print("huge commands counted:", got)
    assert got == {"too_large": 5, "bad_length": 1, "no_source": 1}, got
    rows = tick_rows(log)
    period_us = 1e6 / 30
    first_active = next(i for i, r in enumerate(rows) if r["source"] == "active")
    after = rows[first_active:]
    late = [r for r in after if int(r["lateness_us"]) > period_us]
    fallback = [r for r in after if r["source"] == "fallback"]
    held = [r for r in after if r["source"] == "held"]
    print(f"{len(after)} ticks: {len(late)} late by > 1 period, {len(held)} held, {len(fallback)} fallback; "
          f"max lateness {max(int(r['lateness_us']) for r in after)} us")
    lv = values(diag, "loop")
    wd = values(diag, "watchdog")
    assert int(lv["overruns"]) == int(l0["overruns"]), (l0, lv)
    assert not late, late[:5]
    assert int(wd["lost_events"]) == 0 and not fallback, (wd, fallback[:5])


@pytest.mark.timeout(120)
def test_a_flood_of_wrong_stamps_does_not_lose_the_active_controller(stack, ros_factory):
    sim = stack.sim("--active", "lqr", "--initial-angle-rad", "0.05")
    stack.controller("lqr")
    ros = ros_factory(name="flooder")
    diag = ros.record("/diagnostics")
    assert wait_until(lambda: loop_started(diag), 30), "closed loop did not start"
    from sensor_msgs.msg import JointState

    pub = ros.node.create_publisher(JointState, "/joint_command", reliable(1000))
    assert wait_until(lambda: pub.get_subscription_count() >= 1, 10)
    time.sleep(0.5)
    c0, w0 = values(diag, "commands"), values(diag, "watchdog")
    m = JointState()
    m.header.frame_id = "lqr"
    m.name = ["ankle"]
    m.effort = [1.0]
    rate_hz, seconds = 7400, 12.0
    sent = 0
    t0 = time.monotonic()
    while (now := time.monotonic()) < t0 + seconds:
        # Batches every 5 ms, stamps off the grid (sim time is < 1e5 s).
        for _ in range(int(rate_hz * 0.005)):
            m.header.stamp.sec = 200_000 + sent
            pub.publish(m)
            sent += 1
        time.sleep(max(0.0, t0 + sent / rate_hz - time.monotonic()))
    achieved = sent / (time.monotonic() - t0)
    time.sleep(2.5)
    assert sim.alive(), sim.output()[-3000:]
    c1, w1 = values(diag, "commands"), values(diag, "watchdog")
    wrong = int(c1["rejected_command_wrong_stamp"]) - int(c0["rejected_command_wrong_stamp"])
    lost = int(w1["lost_events"]) - int(w0["lost_events"])
    fallback = int(c1["fallback_ticks"]) - int(c0["fallback_ticks"])
    print(f"sent {sent} at {achieved:.0f}/s; {wrong} counted wrong_stamp; {lost} lost, {fallback} fallback ticks, "
          f"{int(c1['stale_ticks']) - int(c0['stale_ticks'])} held")
    # The flood reached the sim (a kernel socket overflow may drop part of it).
    assert wrong > 0.1 * sent, (wrong, sent)
    assert lost == 0 and fallback == 0, (w1, c1)


@pytest.mark.timeout(90)
def test_an_impulse_with_a_huge_frame_id_is_refused_and_counted(stack, ros_factory):
    sim = stack.sim("--active", "lqr")
    stack.controller("lqr")
    ros = ros_factory(name="pusher")
    diag = ros.record("/diagnostics")
    assert wait_until(lambda: loop_started(diag, n=10), 30), "closed loop did not start"
    from geometry_msgs.msg import WrenchStamped

    pub = ros.publisher("/impulse")
    assert ros.wait_subscribers("/impulse", 1)
    from rclpy.duration import Duration

    for frame in ("x" * 10_000_000, "y" * 300):
        m = WrenchStamped()
        m.header.frame_id = frame
        m.wrench.torque.y = 1.0
        pub.publish(m)
        assert pub.wait_for_all_acked(Duration(seconds=10))
    t = time.monotonic()
    assert wait_until(lambda: last_diag(diag) is not None and diag.snapshot()[-1].t > t + 1.1, 5)
    i1 = values(diag, "impulses")
    print("impulses:", {k: v for k, v in i1.items() if v != "0"})
    assert int(i1["applied"]) == 0, i1
    assert int(i1.get("rejected_impulse_too_large", 0)) == 1, i1
    assert int(i1.get("rejected_impulse_bad_frame_id", 0)) == 1, i1
    # A valid one still lands.
    assert ros.impulse((0.0, 1.0, 0.0))
    assert wait_until(lambda: int(values(diag, "impulses").get("applied", 0)) == 1, 5), values(diag, "impulses")
    assert sim.alive()
