"""Faults: processes die under the running loop.

* The sim is killed and restarted while controllers run: they keep running,
  answer the new sim's states, and never publish a NaN/∞.
* A standby controller is killed: the active one is unaffected, a switch to
  the dead one is refused.
* The active controller (or the switch target) is killed during a switch: the
  switch completes or is refused; afterwards exactly one controller is named
  everywhere (parameter, /active_controller, diagnostics), and if it is dead
  the diagnostics say so at level ERROR — never "none, silently".
* The recorder is killed mid-run: what it wrote is readable.
"""

from __future__ import annotations

import math
import signal
import threading
import time

import pytest

from harness import Stack, binary, controller_of, diag_status, diag_values, stamp_s, wait_until
from harness.fuzzwire import gain_from_log, law_matches

RATE = 30.0




def ns(msg) -> int:
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


def last(rec):
    m = rec.msgs()
    return m[-1] if m else None


def wd(diag) -> dict:
    d = last(diag)
    return diag_values(d, "watchdog") if d else {}


def cmd_counts(diag) -> dict:
    d = last(diag)
    return diag_values(d, "commands") if d else {}


def level(status) -> int:
    lv = status.level
    return lv[0] if isinstance(lv, (bytes, bytearray)) else int(lv)


def heard(diag, name: str) -> int:
    return int(cmd_counts(diag).get(f"heard_{name}", 0))


def fresh(diag, timeout: float = 4.0):
    t = time.monotonic()
    assert wait_until(lambda: diag.snapshot() and diag.snapshot()[-1].t > t + 0.05, timeout), "no fresh diagnostics"
    return diag.snapshot()[-1].msg


def law_sources(states, gains: dict[str, tuple[float, float]]) -> list[str]:
    """Who set the torque over each tick: the controller whose law on the
    previous state gives the effort (recomputed from K), 'held', 'zero'."""
    out = []
    for prev, cur in zip(states, states[1:]):
        e = cur.effort[0]
        match = [name for name, kk in gains.items() if law_matches(kk, prev.position[0], prev.velocity[0], e)]
        if len(match) == 1:
            out.append(match[0])
        elif len(match) > 1:
            out.append("either")  # both laws give this torque (θ, ω ≈ 0)
        elif e == prev.effort[0]:
            out.append("held")
        elif e == 0.0:
            out.append("zero")
        else:
            out.append("?")
    return out


def start_loop(stack, ros, active="lqr", *sim_args, laws=("lqr", "gains")):
    sim = stack.sim("--active", active, "--initial-angle-rad", "0.1", *sim_args)
    ctls = {law: stack.controller(law) for law in laws}
    js = ros.record("/joint_states")
    cmds = ros.record("/joint_command")
    diag = ros.record("/diagnostics")
    act = ros.record("/active_controller")
    assert wait_until(lambda: all(heard(diag, n) > 20 for n in laws), 30), f"loop did not start: {cmd_counts(diag)}"
    k = {law: gain_from_log(ctls[law].output()) for law in laws if law in ("lqr", "gains")}
    assert all(k.values()), f"no K in the controllers' logs: {k}"
    return sim, ctls, js, cmds, diag, act, k


def get_param_retry(ros, node: str, name: str, tries: int = 3):
    """rclpy's discovery of a Rust node's parameter services can take a while
    on a loaded box: retry before calling it a failure."""
    for i in range(tries):
        try:
            v = ros.get_param(node, name, timeout=10.0)
            return tuple(v) if isinstance(v, list) else v
        except TimeoutError:
            if i == tries - 1:
                raise
    raise AssertionError("unreachable")


def assert_all_commands_finite(cmds) -> None:
    bad = [(m.header.frame_id, stamp_s(m), list(m.velocity), list(m.effort)) for m in cmds.msgs()
           if not all(math.isfinite(x) for x in [*m.effort, *m.velocity])]
    assert not bad, f"non-finite commands on /joint_command: {bad[:10]}"


# -- the sim dies -------------------------------------------------------------------


def test_sim_killed_and_restarted_controllers_resume_and_never_publish_nan(stack, ros):
    sim, ctls, js, cmds, diag, act, k = start_loop(stack, ros)
    time.sleep(1.5)
    for round_, (sig, restart_args) in enumerate(
        [(signal.SIGKILL, ["--active", "gains", "--initial-angle-rad=-0.08"]),
         (signal.SIGTERM, ["--active", "lqr", "--initial-angle-rad", "0.05"])]
    ):
        old_t = stamp_s(js.msgs()[-1])
        sim.signal(sig)
        assert sim.wait(5.0) is not None, "sim did not die"
        t_dead = time.monotonic()
        time.sleep(1.5)  # controllers with no sim: nothing to answer, must stay up
        assert all(c.alive() for c in ctls.values()), stack.logs()[-3000:]
        n_silent = [m for m in cmds.snapshot() if m.t > t_dead + 0.2]
        assert not n_silent, f"commands with no sim running: {[stamp_s(m.msg) for m in n_silent][:5]}"

        t_restart = time.monotonic()
        sim = stack.sim(*restart_args, name=f"sim{round_ + 1}")
        active = restart_args[1]
        # The new sim starts again at t = 0 and hears both controllers.
        assert wait_until(lambda: all(heard(diag, n) > 30 for n in ctls) and wd(diag).get("state") == "ok"
                          and last(diag) is not None and diag.snapshot()[-1].t > t_restart, 30), (
            f"controllers did not resume on the new sim: {last(diag) and diag_values(last(diag), 'commands')}")
        time.sleep(1.5)
        new_states = [s.msg for s in js.snapshot() if s.t > t_restart]
        # (rclpy may discover the new sim a second or so after its first tick.)
        assert new_states and stamp_s(new_states[0]) < min(old_t, 4.0), "the new sim's time did not restart"
        new_stamps = {ns(m) for m in new_states}
        for name in ctls:
            answered = {ns(s.msg) for s in cmds.snapshot() if s.t > t_restart and controller_of(s.msg) == name}
            assert len(answered & new_stamps) >= 0.8 * len(new_states), (
                f"{name} answered {len(answered & new_stamps)}/{len(new_states)} of the new sim's states")
        srcs = law_sources(new_states[len(new_states) // 2:], k)
        assert srcs.count(active) + srcs.count("either") >= 0.8 * len(srcs), f"{active} not in charge of the new sim: {srcs}"
        assert wait_until(lambda: act.msgs() and act.msgs()[-1].data == active, 5), [m.data for m in act.msgs()]
    assert abs(js.msgs()[-1].position[0]) < 0.05
    assert_all_commands_finite(cmds)
    assert all(c.alive() for c in ctls.values())


# -- a controller dies --------------------------------------------------------------


def test_standby_killed_active_unaffected_and_switch_to_it_refused(stack, ros):
    sim, ctls, js, cmds, diag, act, k = start_loop(stack, ros)
    time.sleep(1.0)
    fresh(diag)
    c0 = cmd_counts(diag)
    ctls["gains"].kill()
    t_kill = time.monotonic()
    time.sleep(3.0)
    c1 = diag_values(fresh(diag), "commands")
    w = wd(diag)
    assert sim.alive() and ctls["lqr"].alive()
    assert w["state"] == "ok" and w["active_controller"] == "lqr", w
    assert int(c1["stale_ticks"]) - int(c0["stale_ticks"]) <= 3, (c0, c1)
    states = [s.msg for s in js.snapshot() if s.t > t_kill]
    srcs = law_sources(states, k)
    assert srcs.count("lqr") + srcs.count("either") >= 0.9 * len(srcs), srcs
    res = ros.set_param("sim", "active_controller", "gains")
    assert not res.successful and "silent" in res.reason, res
    assert [m.data for m in act.msgs()] == ["lqr"]
    assert get_param_retry(ros, "sim", "active_controller") == "lqr"


SWITCH_CASES = [
    # (who dies, failover, delay of the kill relative to the switch request, s)
    ("old_active", None, 0.0),
    ("old_active", None, 0.02),
    ("new_target", None, 0.0),
    ("new_target", "lqr", -0.05),
]


@pytest.mark.parametrize("victim,failover,delay", SWITCH_CASES,
                         ids=[f"{v}-failover_{f}-kill{d:+.2f}s" for v, f, d in SWITCH_CASES])
def test_controller_killed_during_a_switch_leaves_exactly_one_in_charge(stack, ros, victim, failover, delay):
    extra = ["--failover", failover] if failover else []
    sim, ctls, js, cmds, diag, act, k = start_loop(stack, ros, "lqr", *extra)
    time.sleep(1.0)
    dead = "lqr" if victim == "old_active" else "gains"
    alive = "gains" if dead == "lqr" else "lqr"

    def kill():
        if delay > 0:
            time.sleep(delay)
        ctls[dead].signal(signal.SIGKILL)

    killer = threading.Thread(target=kill)
    if delay < 0:  # the target dies just before the request
        ctls[dead].signal(signal.SIGKILL)
        time.sleep(-delay)
    else:  # the victim dies while the request is in flight
        killer.start()
    res = ros.set_param("sim", "active_controller", "gains")
    if delay >= 0:
        killer.join()
    ctls[dead].wait(5.0)
    # Let the watchdog run out (3 ticks) and a failover/diagnostics cycle pass.
    time.sleep(2.5)
    d = fresh(diag)
    w = diag_values(d, "watchdog")
    status = diag_status(d, "watchdog")
    named = {
        "parameter": get_param_retry(ros, "sim", "active_controller"),
        "/active_controller": act.msgs()[-1].data,
        "diagnostics": w["active_controller"],
    }
    print(f"switch {'accepted' if res.successful else 'refused: ' + res.reason}; now {named}, watchdog {w}")
    assert len(set(named.values())) == 1, f"the nodes disagree on who is in charge: {named}"
    in_charge = named["parameter"]
    assert in_charge in ("lqr", "gains")
    if not res.successful:
        assert in_charge == "lqr", "a refused switch changed the active controller"
    states = [s.msg for s in js.snapshot()][-20:]
    srcs = law_sources(states, k)
    if in_charge == alive:
        assert w["state"] == "ok", w
        assert srcs[-10:].count(alive) + srcs[-10:].count("either") >= 8, f"{alive} named but not applied: {srcs}"
    else:
        # A dead controller is named: that is only acceptable loudly.
        assert w["state"] == "lost" and level(status) == 2, (w, status)
        assert dead in status.message and w["lost_controller"] == dead, (status.message, w)
        assert all(s in ("zero", "held") for s in srcs[-10:]), srcs
    # Never two: every tick's torque is one law's value (or hold / fallback).
    assert "?" not in law_sources([s.msg for s in js.snapshot()][-90:], k)
    if failover == alive:
        assert in_charge == alive, "failover did not take over from the dead controller"
    assert sim.alive() and ctls[alive].alive()
    assert_all_commands_finite(cmds)


# -- the recorder dies --------------------------------------------------------------


def test_recorder_killed_mid_run_bag_is_readable(stack, ros, tmp_path):
    binary("record")  # skips (or fails) before the loop starts when it is not built
    mcap_reader = pytest.importorskip("mcap.reader")
    from rosbags.highlevel import AnyReader

    sim, ctls, js, cmds, diag, act, k = start_loop(stack, ros)
    bag = tmp_path / "bag"
    rec = stack.start("record", "record", "-o", bag)
    time.sleep(4.0)
    rec.signal(signal.SIGKILL)
    assert rec.wait(5.0) is not None
    assert sim.alive() and all(c.alive() for c in ctls.values()), "killing the recorder disturbed the stack"
    files = sorted(bag.glob("*.mcap"))
    assert files, f"no .mcap in {bag}: {list(bag.iterdir())}"
    # As it is on disk (no footer, no summary): a streaming MCAP reader gets
    # the messages up to the last flushed chunk.
    n_stream = 0
    with open(files[0], "rb") as f:
        try:
            for _schema, channel, _message in mcap_reader.NonSeekingReader(f).iter_messages():
                n_stream += 1
        except Exception as e:  # noqa: BLE001 - the unfinished tail
            print(f"stream read stopped at the unfinished tail after {n_stream} messages: {e!r}")
    # (Informational: the recorder writes each chunk's length as a
    # placeholder patched on close, so the unfinished file may stop a plain
    # MCAP stream reader at the first open chunk; `--recover` is the contract.)
    # After `record --recover` rosbag2 tooling (rosbags) reads it all.
    out = stack.run("recover", "record", "--recover", bag, timeout=60).completed()
    assert out.returncode == 0, out.stderr
    counts: dict[str, int] = {}
    with AnyReader([bag]) as reader:
        for conn, _t, raw in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            reader.deserialize(raw, conn.msgtype)
    print("recovered bag:", counts)
    # ~4 s at 30 Hz, minus at most one flush interval (0.5 s) lost to SIGKILL.
    assert counts.get("/joint_states", 0) >= 2.5 * RATE, counts
    assert counts.get("/joint_command", 0) >= 2 * 2.5 * RATE, counts
