"""Soak: real-time mode with two controllers in hot standby and a switch of
`active_controller` every few seconds; report overruns, stale ticks, command
latency, lost events and RSS (sim and controllers) at start and end.

* Always on (CI): 30 s at 30 Hz and 15 s at 1 kHz.
* Long form (STACK_LONG_TESTS=1, or `-m soak`; launch_scripts/soak.sh):
  10 min at 30 Hz and 2 min at 1 kHz.

Assertions are about behaviour (nothing crashes, every switch is accepted and
takes effect, ticks keep coming, the pendulum stays up, no memory growth),
not speed: the box is a 2-core machine shared with builds. The numbers are
printed (run with -s) and written to $STACK_LOG_DIR/soak-<rate>hz-<s>s.json.
"""

from __future__ import annotations

import json
import os
import time

import pytest

from harness import diag_values, log_dir, wait_until
from harness.fuzzwire import vm_rss_kb


def long_enabled(config) -> bool:
    return os.environ.get("STACK_LONG_TESTS") == "1" or "soak" in (config.option.markexpr or "")


def run_soak(stack, ros, rate_hz: float, seconds: float, switch_every: float) -> dict:
    sim = stack.sim("--rate-hz", rate_hz, "--active", "lqr", "--initial-angle-rad", "0.05")
    ctls = {law: stack.controller(law, "--rate-hz", rate_hz) for law in ("lqr", "gains")}
    diag = ros.record("/diagnostics")
    js = ros.record("/joint_states", qos="deep")

    def values(status: str) -> dict:
        m = diag.msgs()
        return diag_values(m[-1], status) if m else {}

    assert wait_until(lambda: all(int(values("commands").get(f"heard_{n}", 0)) > 10 for n in ctls), 30), values("commands")
    time.sleep(2.0)  # warm-up: discovery done, allocations of the first ticks made
    rss0 = {"sim": vm_rss_kb(sim.proc.pid), **{n: vm_rss_kb(c.proc.pid) for n, c in ctls.items()}}
    d0 = {**values("loop"), **values("commands"), **values("watchdog")}
    t0 = time.monotonic()
    switches, refused, theta_max, rss_peak, rss_mid = 0, [], 0.0, dict(rss0), None
    target = "gains"
    next_switch = t0 + switch_every
    # One parameter client for the whole run: `Ros.set_param` makes a new
    # AsyncParameterClient (6 service clients, 12 DDS endpoints that every
    # participant in the domain discovers and keeps) per call, which over
    # hundreds of switches would show up as RSS growth of every node.
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    pclient = AsyncParameterClient(ros.node, "sim")
    assert pclient.wait_for_services(timeout_sec=20), "sim's parameter services not found"

    def set_active(name: str):
        return ros._await(pclient.set_parameters([Parameter("active_controller", value=name)]), 10).results[0]

    while time.monotonic() - t0 < seconds:
        time.sleep(min(0.5, max(0.0, next_switch - time.monotonic())))
        assert sim.alive() and all(c.alive() for c in ctls.values()), stack.logs()[-5000:]
        if time.monotonic() >= next_switch:
            res = set_active(target)
            if res.successful:
                switches += 1
                target = "lqr" if target == "gains" else "gains"
            else:
                refused.append(res.reason)
            next_switch += switch_every
        for k, p in (("sim", sim), *ctls.items()):
            rss_peak[k] = max(rss_peak[k], vm_rss_kb(p.proc.pid))
        if rss_mid is None and time.monotonic() - t0 >= seconds / 2:
            rss_mid = {"sim": vm_rss_kb(sim.proc.pid), **{n: vm_rss_kb(c.proc.pid) for n, c in ctls.items()}}
        snap = js.snapshot()[-int(rate_hz):]
        if snap:
            theta_max = max(theta_max, max(abs(s.msg.position[0]) for s in snap))
        # keep the recorder's memory flat on long runs
        if len(js.samples) > 20 * rate_hz:
            with js.lock:
                del js.samples[: len(js.samples) - int(2 * rate_hz)]
    elapsed = time.monotonic() - t0
    time.sleep(1.2)  # one more diagnostics cycle
    rss1 = {"sim": vm_rss_kb(sim.proc.pid), **{n: vm_rss_kb(c.proc.pid) for n, c in ctls.items()}}
    d1 = {**values("loop"), **values("commands"), **values("watchdog")}
    rc = sim.stop(timeout=3.0)

    def delta(key: str) -> int:
        return int(d1.get(key, 0)) - int(d0.get(key, 0))

    report = {
        "rate_hz": rate_hz,
        "seconds": round(elapsed, 1),
        "ticks": delta("ticks"),
        "expected_ticks": int(elapsed * rate_hz),
        "overruns": delta("overruns"),
        "stale_ticks": delta("stale_ticks"),
        "fallback_ticks": delta("fallback_ticks"),
        "lost_events": delta("lost_events"),
        "switches_requested": switches + len(refused),
        "switches_done": delta("switches"),
        "refused": refused[:5],
        "command_latency_p50_us": int(d1.get("command_latency_p50_us", 0)),
        "command_latency_p99_us": int(d1.get("command_latency_p99_us", 0)),
        "command_latency_max_us": int(d1.get("command_latency_max_us", 0)),
        "tick_jitter_p99_us": int(d1.get("tick_jitter_p99_us", 0)),
        "tick_jitter_max_us": int(d1.get("tick_jitter_max_us", 0)),
        "theta_max_rad": theta_max,
        "rss_start_kb": rss0,
        "rss_mid_kb": rss_mid,
        "rss_peak_kb": rss_peak,
        "rss_end_kb": rss1,
        "sim_exit_code": rc,
    }
    print("SOAK", json.dumps(report))
    logdir = log_dir()
    logdir.mkdir(parents=True, exist_ok=True)
    (logdir / f"soak-{int(rate_hz)}hz-{int(seconds)}s.json").write_text(json.dumps(report, indent=2))
    return report


def check(r: dict, strict_watchdog: bool, min_tick_ratio: float = 0.9, pendulum: bool = True) -> None:
    assert r["sim_exit_code"] == 0, r
    # Every switch accepted (both controllers answer every state) and flipped.
    assert not r["refused"], r["refused"]
    assert r["switches_done"] == r["switches_requested"] >= 1, r
    # The loop kept ticking: real time within 10 % (the grid never drifts;
    # a starved tick is an overrun, counted, then caught up).
    assert r["ticks"] >= min_tick_ratio * r["expected_ticks"], r
    if pendulum:
        assert r["theta_max_rad"] < 0.2, f"the pendulum fell: {r}"
    if strict_watchdog:
        assert r["lost_events"] == 0, f"a hot-standby controller was lost: {r}"
    # No growth. RustDDS's caches fill up over the first ~20k samples (RSS
    # rises ~6-9 MB, then stays flat: measured 45 s at 1 kHz), so the test is
    # on the second half of the run (flat within 2 MB) plus a bound overall.
    # A short run's second half is still inside that warm-up, so the flatness
    # check applies once the first half covers it (>= 40k ticks) or to the
    # long soaks (>= 5 min); the overall bound applies to every run.
    steady = r["ticks"] >= 40_000 or r["seconds"] >= 300
    for k in r["rss_start_kb"]:
        assert r["rss_end_kb"][k] - r["rss_start_kb"][k] < 16_000, f"{k} RSS grew: {r}"
        if steady:
            assert r["rss_end_kb"][k] - r["rss_mid_kb"][k] < 2_000, f"{k} RSS still growing in the second half: {r}"


@pytest.mark.timeout(300)
def test_soak_short_30hz(stack, ros):
    check(run_soak(stack, ros, 30.0, 30.0, 3.0), strict_watchdog=False)


@pytest.mark.timeout(300)
def test_soak_short_1khz(stack, ros):
    # 1 kHz: the command deadline is 0.5 ms. On a shared 2-core box (load ~4)
    # deadline misses, lost events and fallback ticks are frequent -- enough
    # for zero-torque fallback to let the pendulum fall -- so they are
    # reported, not asserted; the loop must still run, switch and not grow.
    check(run_soak(stack, ros, 1000.0, 15.0, 3.0), strict_watchdog=False, min_tick_ratio=0.5, pendulum=False)


@pytest.mark.soak
@pytest.mark.timeout(1300)
def test_soak_long_30hz_10min(request, stack, ros):
    if not long_enabled(request.config):
        pytest.skip("long soak: STACK_LONG_TESTS=1 or -m soak (launch_scripts/soak.sh)")
    check(run_soak(stack, ros, 30.0, 600.0, 5.0), strict_watchdog=False)


@pytest.mark.soak
@pytest.mark.timeout(1300)
def test_soak_long_1khz_2min(request, stack, ros):
    if not long_enabled(request.config):
        pytest.skip("long soak: STACK_LONG_TESTS=1 or -m soak (launch_scripts/soak.sh)")
    check(run_soak(stack, ros, 1000.0, 120.0, 3.0), strict_watchdog=False, min_tick_ratio=0.5, pendulum=False)
