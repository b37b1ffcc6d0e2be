"""Bad input: randomised malformed messages on every topic the nodes subscribe,
raw garbage datagrams at the DDS ports, and bad configuration.

The sim must keep ticking on schedule, apply none of it (the torque in
/joint_states is always the active controller's command; no impulse lands),
count every rejection in /diagnostics by reason, and keep its memory bounded.
Controllers must never answer garbage with a non-finite command.
"""

from __future__ import annotations

import math
import os
import random
import subprocess
import time
from pathlib import Path

import pytest

from harness import Stack, alarm_deadline, diag_status, diag_values, stamp_s, wait_until
from harness import fuzzwire as fw

SEED = int(os.environ.get("STACK_FUZZ_SEED", "0")) or random.randrange(1, 2**31)
N_COMMANDS = 8400  # 1200 of each of the 7 command reasons
N_IMPULSES = 3600
N_STATES = 2000
N_DATAGRAMS = 3000


@pytest.fixture(autouse=True)
def _deadline(request):
    yield from alarm_deadline(request, 240)


def last_diag(rec):
    msgs = rec.msgs()
    return msgs[-1] if msgs else None


def counters(rec) -> tuple[dict, dict, dict]:
    d = last_diag(rec)
    if d is None:
        return {}, {}, {}
    return diag_values(d, "commands"), diag_values(d, "impulses"), diag_values(d, "loop")


def fresh_diag(rec, after: float, timeout: float = 5.0):
    """The first /diagnostics received after monotonic time `after`."""
    assert wait_until(lambda: rec.snapshot() and rec.snapshot()[-1].t > after, timeout), "no fresh /diagnostics"
    return rec.snapshot()[-1].msg


def publish_paced(pub, items, seconds: float) -> None:
    """Publish `items` evenly over `seconds` (batches every 10 ms)."""
    items = list(items)
    batches = max(1, int(seconds / 0.01))
    per = math.ceil(len(items) / batches)
    t0 = time.monotonic()
    for b in range(batches):
        for m in items[b * per:(b + 1) * per]:
            pub.publish(m)
        sleep = t0 + (b + 1) * 0.01 - time.monotonic()
        if sleep > 0:
            time.sleep(sleep)


def test_malformed_states_never_make_a_controller_publish_non_finite(stack, ros_factory):
    """Fake /joint_states (NaN/∞, absurd magnitudes, wrong lengths) and garbage
    /active_controller: every controller law keeps running and never puts a
    NaN or ∞ on /joint_command. Their stamps are off the tick grid, so their
    answers can never be applied either."""
    rng = random.Random(SEED + 1)
    sim = stack.sim("--active", "gains", "--initial-angle-rad", "0.1")
    ctls = [stack.controller(law) for law in ("lqr", "gains", "servo", "open_loop")]
    ros = ros_factory(name="liar")
    cmds = ros.record("/joint_command")
    diag = ros.record("/diagnostics")
    assert wait_until(lambda: all(int(counters(diag)[0].get(f"heard_{n}", 0)) > 10
                                  for n in ("lqr", "gains", "servo", "open_loop")), 30), counters(diag)[0]
    pub = ros.publisher("/joint_states")
    assert ros.wait_subscribers("/joint_states", 4, timeout=15), (
        f"{pub.get_subscription_count()} subscribers matched; alive: {[c.alive() for c in ctls]}; "
        f"graph: {sorted(i.node_name for i in ros.node.get_subscriptions_info_by_topic('/joint_states'))}")
    from std_msgs.msg import String

    publish_paced(pub, list(fw.malformed_states(rng, N_STATES, "ankle")), 4.0)
    liar = ros.publisher("/active_controller")
    for _ in range(100):
        liar.publish(String(data=rng.choice(["", "lqr", "servo", "nobody", "x" * 1000, "\x07"])))
    time.sleep(2.0)
    assert sim.alive() and all(c.alive() for c in ctls), stack.logs()[-4000:]
    bad = [(m.header.frame_id, list(m.velocity), list(m.effort)) for m in cmds.msgs()
           if not (fw.finite(m.effort) and fw.finite(m.velocity))]
    assert not bad, f"non-finite commands published: {bad[:10]}"
    # Fake states carry stamps sim time never reaches (< 0 or >= 1e5 s): a
    # controller that answered one was fed the malformed stream.
    reached = {m.header.frame_id for m in cmds.msgs()
               if m.header.stamp.sec < 0 or m.header.stamp.sec >= 100_000}
    assert reached == {"lqr", "gains", "servo", "open_loop"}, f"fake states reached only {reached}"
    print(f"malformed states reached {sorted(reached)}; none answered with NaN/inf")
    c = counters(diag)[0]
    # The sim's loop was unaffected: gains still in charge, commands applied.
    n0 = int(c["applied_commands"])
    time.sleep(1.5)
    c = counters(diag)[0]
    assert int(c["applied_commands"]) > n0 + 20, c
    assert diag_values(last_diag(diag), "watchdog")["active_controller"] == "gains"


@pytest.mark.timeout(300)
@pytest.mark.disruptive
def test_malformed_flood_is_rejected_counted_and_applies_nothing(stack, ros_factory):
    print(f"fuzz seed {SEED} (STACK_FUZZ_SEED={SEED} to replay)")
    rng = random.Random(SEED)
    sim = stack.sim("--active", "lqr", "--initial-angle-rad", "0.15")
    lqr = stack.controller("lqr")
    ros = ros_factory(name="fuzzer")
    js = ros.record("/joint_states")
    diag = ros.record("/diagnostics")
    active = ros.record("/active_controller")
    assert wait_until(lambda: int(counters(diag)[0].get("heard_lqr", 0)) > 30, 30), "closed loop did not start"
    assert ros.wait_subscribers("/joint_command", 1) and ros.wait_subscribers("/impulse", 1)
    time.sleep(1.0)

    c0, i0, l0 = counters(diag)
    rss0 = fw.vm_rss_kb(sim.proc.pid)
    rss_ctl0 = fw.vm_rss_kb(lqr.proc.pid)

    # The flood: commands, impulses and raw datagrams interleaved over ~12 s.
    command_items = list(fw.malformed_commands(rng, N_COMMANDS, "ankle", "lqr"))
    impulse_items = list(fw.malformed_impulses(rng, N_IMPULSES))
    sent_cmd = {r: 0 for r in fw.COMMAND_REASONS}
    sent_imp = {r: 0 for r in fw.IMPULSE_REASONS}
    for r, _ in command_items:
        sent_cmd[r] += 1
    for r, _ in impulse_items:
        sent_imp[r] += 1
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState

    deep = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
    cmd_pub = ros.node.create_publisher(JointState, "/joint_command", deep)
    imp_pub = ros.node.create_publisher(WrenchStamped, "/impulse", deep)
    assert wait_until(lambda: cmd_pub.get_subscription_count() >= 1 and imp_pub.get_subscription_count() >= 1, 10)
    time.sleep(0.5)

    t_start = time.monotonic()
    ports = fw.dds_ports(stack.domain)
    chunks = 24
    for k in range(chunks):
        sl = lambda items: items[k * len(items) // chunks:(k + 1) * len(items) // chunks]  # noqa: E731
        publish_paced(cmd_pub, [m for _, m in sl(command_items)], 0.25)
        publish_paced(imp_pub, [m for _, m in sl(impulse_items)], 0.15)
        fw.spray_udp(rng, ports, N_DATAGRAMS // chunks)
        assert sim.alive(), f"sim died during the flood:\n{sim.output()[-3000:]}"
    t_end = time.monotonic()
    time.sleep(2.5)  # let the last samples drain and a diagnostics cycle pass

    assert sim.alive() and lqr.alive(), stack.logs()[-4000:]
    d = fresh_diag(diag, time.monotonic())
    c1, i1, l1 = diag_values(d, "commands"), diag_values(d, "impulses"), diag_values(d, "loop")
    rss1 = fw.vm_rss_kb(sim.proc.pid)
    rss_ctl1 = fw.vm_rss_kb(lqr.proc.pid)

    # 1. Every reason was counted, never more than was sent. DDS keep-last
    #    history may drop a few samples of a flood, so "most", not "all".
    delta_cmd = {r: int(c1[f"rejected_command_{r}"]) - int(c0[f"rejected_command_{r}"]) for r in fw.COMMAND_REASONS}
    delta_imp = {r: int(i1[f"rejected_impulse_{r}"]) - int(i0[f"rejected_impulse_{r}"]) for r in fw.IMPULSE_REASONS}
    print("sent commands", sent_cmd, "counted", delta_cmd)
    print("sent impulses", sent_imp, "counted", delta_imp)
    for r in fw.COMMAND_REASONS:
        assert 0 < delta_cmd[r], f"no rejected_command_{r} counted: {delta_cmd}"
        # wrong_stamp may also count a late answer of lqr itself.
        if r != "wrong_stamp":
            assert delta_cmd[r] <= sent_cmd[r], (r, delta_cmd, sent_cmd)
    for r in fw.IMPULSE_REASONS:
        assert 0 < delta_imp[r] <= sent_imp[r], (r, delta_imp, sent_imp)
    total_sent = sum(sent_cmd.values()) + sum(sent_imp.values())
    total_counted = sum(delta_cmd.values()) + sum(delta_imp.values())
    assert total_counted >= 0.5 * total_sent, f"only {total_counted}/{total_sent} malformed messages counted"
    assert int(c1["rejected_command_too_many_sources"]) == 0, "the fuzz must not have filled the source registry"
    assert int(i1["applied"]) == int(i0["applied"]) == 0, "an impulse was applied"
    assert set(k for k in c1 if k.startswith("heard_")) == {"heard_lqr"}, c1

    # 2. The sim kept ticking on schedule.
    states = [s for s in js.snapshot() if t_start <= s.t <= t_end]
    rate = len(states) / (t_end - t_start)
    ticks = int(l1["ticks"]) - int(l0["ticks"])
    print(f"during the flood: {rate:.1f} states/s received, ticks {ticks}, overruns {l1['overruns']}, "
          f"max jitter {l1['tick_jitter_max_us']} us, stale {int(c1['stale_ticks']) - int(c0['stale_ticks'])}, "
          f"fallback {int(c1['fallback_ticks']) - int(c0['fallback_ticks'])}, RSS sim {rss0} -> {rss1} kB, lqr {rss_ctl0} -> {rss_ctl1} kB")
    assert rate > 24.0, f"state rate fell to {rate:.1f} Hz"
    stamps = [stamp_s(s.msg) for s in states]
    assert all(b > a for a, b in zip(stamps, stamps[1:])), "sim time did not advance monotonically"

    # 3. Nothing of it was applied: the torque over every tick k is lqr's law
    #    on state k, u = -(K0·θ_k + K1·ω_k) (recomputed here from K in lqr's
    #    start-up log, to 1e-6 relative), or
    #    the held previous torque, or the sim's zero fallback (the watchdog may
    #    declare lqr lost if the flood starves it of CPU for 3 ticks). Never a
    #    value we fuzzed. (The rclpy recorder of /joint_command is flooded by
    #    our own messages, so the law is the reference, not the recording.)
    k = fw.gain_from_log(lqr.output())
    assert k, f"no K in lqr's log: {lqr.output()[:500]}"
    fuzzed = {m.effort[0] for _, m in command_items if not isinstance(m, bytes) and len(m.effort) == 1}
    seq = js.msgs()
    i_first = next(i for i, s in enumerate(js.snapshot()) if s.t >= t_start)
    foreign, sources = [], {"lqr": 0, "held": 0, "zero": 0}
    for prev, cur in zip(seq[i_first - 1:], seq[i_first:]):
        e = cur.effort[0]
        u = -(k[0] * prev.position[0] + k[1] * prev.velocity[0])
        if fw.law_matches(k, prev.position[0], prev.velocity[0], e):
            sources["lqr"] += 1
        elif e == prev.effort[0]:
            sources["held"] += 1
        elif e == 0.0:
            sources["zero"] += 1
        else:
            foreign.append((stamp_s(cur), e, u))
        assert e not in fuzzed or e == 0.0, f"a fuzzed torque {e} was applied at t = {stamp_s(cur)}"
    print("torque source per tick during the flood:", sources)
    assert not foreign, f"torques that lqr's law did not give were applied: {foreign[:10]}"
    assert sources["lqr"] >= 0.8 * sum(sources.values()), sources
    # θ stayed on lqr's trajectory: it converged and never jumped.
    thetas = [m.position[0] for m in seq[i_first:]]
    assert all(math.isfinite(t) for t in thetas)
    assert abs(thetas[-1]) < 0.01, f"θ did not converge under lqr: {thetas[-1]}"
    assert max(abs(b - a) for a, b in zip(thetas, thetas[1:])) < 0.02, "θ jumped: something was applied"
    assert all(m.data == "lqr" for m in active.msgs()), [m.data for m in active.msgs()]

    # 4. Memory stayed bounded.
    assert rss1 - rss0 < 40_000, f"sim RSS grew {rss0} -> {rss1} kB"
    assert rss_ctl1 - rss_ctl0 < 40_000, f"controller RSS grew {rss_ctl0} -> {rss_ctl1} kB"

    # 5. The loop still works: a valid impulse now lands, lqr rejects it.
    ros.impulse((0.0, 1.0, 0.0))
    assert wait_until(lambda: int(counters(diag)[1].get("applied", 0)) == 1, 5), counters(diag)[1]
    wd = diag_status(last_diag(diag), "watchdog")
    assert diag_values(last_diag(diag), "watchdog")["state"] in ("ok", "stale"), wd


def test_source_registry_cannot_be_filled_by_fake_frame_ids(stack, ros_factory):
    """64 distinct frame_ids with otherwise valid commands fill the sim's
    registry of sources (MAX_SOURCES). A real controller that starts later
    must still be heard and be switchable to; spoofed names must not lock the
    operator out of switching (or the watchdog out of failover)."""
    sim = stack.sim("--active", "lqr")
    stack.controller("lqr")
    ros = ros_factory(name="spoofer")
    diag = ros.record("/diagnostics")
    assert wait_until(lambda: int(counters(diag)[0].get("heard_lqr", 0)) > 10, 30)
    pub = ros.publisher("/joint_command")
    assert ros.wait_subscribers("/joint_command", 1)
    from sensor_msgs.msg import JointState

    for i in range(80):
        m = JointState()
        m.header.frame_id = f"spoof{i:02d}"
        m.header.stamp.sec, m.header.stamp.nanosec = 1, 1
        m.name, m.effort = ["ankle"], [0.0]
        pub.publish(m)
        time.sleep(0.002)
    time.sleep(1.0)
    stack.controller("gains")
    # gains answers every state; give discovery and a few ticks time.
    time.sleep(4.0)
    res = ros.set_param("sim", "active_controller", "gains")
    assert sim.alive()
    assert res.successful, (
        f"a real controller was locked out by 64 fake frame_ids: {res.reason!r}; "
        f"commands status: {counters(diag)[0]}"
    )


# -- bad configuration ------------------------------------------------------------


def run_bin(exe: str, *args, timeout: float = 20.0) -> subprocess.CompletedProcess:
    s = Stack()  # a domain of its own: a run that gets past its checks is on DDS
    try:
        return s.run(exe, exe, *args, timeout=timeout, env={"RUST_LOG": "info"}).completed()
    finally:
        s.close()


def _params(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "params.yaml"
    p.write_text(text)
    return p


BAD_CONFIGS = [
    ("controller_node", ["--law", "pid"], ["law", "pid"]),
    ("controller_node", ["--bogus-flag"], ["--bogus-flag"]),
    ("controller_node", ["--law", "gains", "--k", "1,nan"], ["k"]),
    ("sim_node", ["--mass-kg=-1"], ["mass"]),
    ("sim_node", ["--erp", "1.5"], ["erp"]),
    ("sim_node", ["--bogus-flag"], ["--bogus-flag"]),
    ("sim_node", ["--rate-hz", "0"], ["rate_hz"]),
    ("sim_node", ["--fallback", "brake"], ["fallback"]),
    ("sim_node", ["--params-file", "@YAML:sim: [unclosed"], ["malformed"]),
    ("sim_node", ["--params-file", "@YAML:sim:\n  ros__parameters:\n    rate_hzz: 1.0\n"], ["rate_hzz"]),
    ("sim_node", ["--params-file", "@YAML:sim:\n  ros__parameters:\n    mass_kg: -2.0\n"], ["mass"]),
    ("sim_node", ["--params-file", "/nonexistent/params.yaml"], ["/nonexistent/params.yaml"]),
]


@pytest.mark.parametrize("exe,args,needles", BAD_CONFIGS, ids=[f"{e}:{' '.join(a)[:40]}" for e, a, _ in BAD_CONFIGS])
def test_bad_configuration_exits_nonzero_with_one_clear_line(require_bins, tmp_path, exe, args, needles):
    args = [str(_params(tmp_path, a[len("@YAML:"):])) if a.startswith("@YAML:") else a for a in args]
    r = run_bin(exe, *args)
    lines = [ln for ln in (r.stderr + r.stdout).splitlines() if ln.strip()]
    assert r.returncode != 0, f"{exe} {args} exited 0"
    assert r.returncode == 2, f"config errors exit 2, got {r.returncode}: {lines}"
    assert len(lines) == 1, f"expected one line, got {len(lines)}:\n" + "\n".join(lines)
    line = lines[0]
    assert line.startswith(f"{exe}: error: "), line
    for n in needles:
        assert n in line, f"{n!r} not named in: {line}"


@pytest.mark.parametrize("exe,args", [
    ("sim_node", ["--initial-angle-rad", "-0.1", "--duration", "0.2"]),
    ("sim_node", ["--initial-rate-rad-s", "-0.5", "--duration", "0.2"]),
])
def test_negative_numbers_are_values_not_flags(require_bins, exe, args):
    """`--initial-angle-rad -0.1` is how everyone types it (ros2 run ... --ros-args
    -p x:=-0.1 aside); clap must take `-0.1` as the value, not as an unknown flag."""
    r = run_bin(exe, *args)
    assert r.returncode == 0, f"{exe} {' '.join(args)} -> {r.returncode}: {(r.stderr + r.stdout).strip()[:300]}"


# -- security, first step: only the active controller's frame_id is applied --------


def test_impostor_with_a_standby_name_is_never_applied(stack, ros_factory):
    """An rclpy node answers every state at once, correctly stamped, with a
    well-formed command under a standby controller's name ('gains'), racing
    lqr. The sim applies only the active controller's frame_id, so none of the
    impostor's torques lands. (This is arbitration, not authentication: a
    writer that claims frame_id 'lqr' would be believed -- see the README.)"""
    sim = stack.sim("--active", "lqr", "--initial-angle-rad", "0.1")
    lqr = stack.controller("lqr")
    ros = ros_factory(name="impostor")
    js = ros.record("/joint_states")
    diag = ros.record("/diagnostics")
    pub = ros.publisher("/joint_command")
    from sensor_msgs.msg import JointState

    TORQUE = 7.25

    def answer(state):
        m = JointState()
        m.header.stamp = state.header.stamp
        m.header.frame_id = "gains"
        m.name, m.effort = list(state.name), [TORQUE]
        pub.publish(m)

    ros.node.create_subscription(JointState, "/joint_states", answer, 10)
    assert wait_until(lambda: int(counters(diag)[0].get("heard_gains", 0)) > 60, 30), counters(diag)[0]
    time.sleep(2.0)
    efforts = [m.effort[0] for m in js.msgs()]
    assert TORQUE not in efforts, "the impostor's torque was applied"
    k = fw.gain_from_log(lqr.output())
    seq = js.msgs()[-45:]
    srcs = [fw.law_matches(k, a.position[0], a.velocity[0], b.effort[0]) or b.effort[0] == a.effort[0]
            for a, b in zip(seq, seq[1:])]
    assert sum(srcs) >= 0.9 * len(srcs), "lqr did not keep control against the impostor"
    assert int(counters(diag)[0]["standby_commands"]) > 60
    assert sim.alive() and lqr.alive()


def test_second_command_for_the_same_tick_is_counted_as_duplicate(stack, ros_factory):
    """Two writers answer every state under the active name 'lqr' (the real
    lqr and an rclpy twin, as a misconfigured second instance would). At most
    one command per tick is applied; the other must be counted -- as
    rejected_command_duplicate while the tick still waits, rejected_command_late
    once its decision is made, wrong_stamp once the next tick began -- and
    applied_commands can never exceed ticks."""
    sim = stack.sim("--active", "lqr")
    stack.controller("lqr")
    ros = ros_factory(name="twin")
    diag = ros.record("/diagnostics")
    pub = ros.publisher("/joint_command")
    from sensor_msgs.msg import JointState

    def answer(state):
        m = JointState()
        m.header.stamp = state.header.stamp
        m.header.frame_id = "lqr"
        m.name, m.effort = list(state.name), [0.0]
        pub.publish(m)

    ros.node.create_subscription(JointState, "/joint_states", answer, 10)
    assert wait_until(lambda: int(counters(diag)[0].get("heard_lqr", 0)) > 200, 30), counters(diag)[0]
    c, _, lp = counters(diag)
    second = sum(int(c.get(f"rejected_command_{r}", 0)) for r in ("duplicate", "late", "wrong_stamp"))
    print({k: c.get(k) for k in ("applied_commands", "rejected_command_duplicate", "rejected_command_late",
                                 "rejected_command_wrong_stamp", "heard_lqr")}, "ticks", lp["ticks"])
    assert sim.alive()
    assert int(c["applied_commands"]) <= int(lp["ticks"]), f"more commands applied than ticks: {c} {lp}"
    # Every 'lqr' command is accounted for: applied, or rejected as a second
    # answer (duplicate / late / wrong_stamp once the next tick began).
    assert int(c["applied_commands"]) + second >= int(c["heard_lqr"]) - 4, f"commands unaccounted for: {c}"
    assert second >= 0.5 * int(lp["ticks"]) - 30, f"second commands not counted: {c}"
