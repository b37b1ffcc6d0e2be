"""What held under careless and hostile use, kept as tests.

* 2,000 sequential parameter sets on a running sim are all answered, and none
  of them costs the loop a stale or fallback tick (the stack under SCHED_FIFO
  when allowed, so the shared machine's load is not counted against it).
* Bad parameter values (−1, 0, 2^40, strings, NaN, an unknown fallback) are
  refused with a reason that names the parameter or its rule, and the value
  stays what it was.
* A billion-laughs params file is refused: exit 2, one line (10 s hang guard).
* A frozen (SIGSTOP'd) active controller is declared lost on its 3rd stale
  tick and ``--failover`` takes over at the next tick (the sim's
  ``--latency-log``: applied source per tick).

Also held, and tested elsewhere: ``record --recover`` after kill -9 restores
every message the bag's closed chunks held, equal to what was published
(test_record.py::test_record_sigkill_loses_at_most_last_chunk).
"""

from __future__ import annotations

import csv
import math
import shutil
import signal
import statistics
import subprocess
import time

import pytest

from harness import binary, controller_of, diag_status, diag_values, level, wait_in_charge, wait_until

TIMEOUT_TICKS = 3


def realtime_prefix() -> list[str]:
    """``chrt -f 50`` (the README's way to run the stack hard real-time) when
    this process may use SCHED_FIFO, else nothing. With it, a late command
    means the stack itself was held up, not that the shared machine was busy."""
    if shutil.which("chrt") and subprocess.run(["chrt", "-f", "50", "true"], capture_output=True).returncode == 0:
        return ["chrt", "-f", "50"]
    return []


def start_rt(stack, name: str, exe: str, *args):
    return stack.spawn(name, [*realtime_prefix(), binary(exe), *args])


def commands_counters_after(diags, t: float, timeout: float = 5.0) -> dict[str, str]:
    """`sim: commands` values of the first /diagnostics received after time `t`
    (time.monotonic()): it counts every tick up to then."""
    assert wait_until(lambda: any(s.t > t for s in diags.snapshot()), timeout), "no /diagnostics after the sets"
    first = next(s for s in diags.snapshot() if s.t > t)
    return diag_values(first.msg, "commands")


# -- parameter sets ---------------------------------------------------------------


def test_2000_sequential_parameter_sets_are_answered_without_stale_ticks(stack, ros):
    rt = realtime_prefix()
    start_rt(stack, "lqr", "controller_node", "--law", "lqr")
    start_rt(stack, "sim", "sim_node", "--active", "lqr")
    diags = wait_in_charge(ros, "lqr")
    # The parameter clients are discovered before the count starts.
    assert ros.set_param("/sim", "fallback_damping", 5.0).successful
    t0 = time.monotonic()
    c0 = commands_counters_after(diags, t0)
    n = 2000
    values = [1.0 + i * 1e-3 for i in range(n)]
    took_ms = []
    for v in values:
        t = time.monotonic()
        res = ros.set_param("/sim", "fallback_damping", v)
        took_ms.append((time.monotonic() - t) * 1e3)
        assert res.successful, f"set {len(took_ms)} of {n} refused: {res.reason!r}"
    t1 = time.monotonic()
    assert ros.get_param("/sim", "fallback_damping") == values[-1]
    c1 = commands_counters_after(diags, t1)
    q = statistics.quantiles(took_ms, n=100)
    print(f"{n} sets in {t1 - t0:.1f} s: p50 {q[49]:.2f} ms, p99 {q[98]:.2f} ms, max {max(took_ms):.2f} ms")
    wd = diag_values(diags.msgs()[-1], "watchdog")
    assert wd.get("state") == "ok" and wd.get("active_controller") == "lqr", wd
    if not rt:
        # At normal priority a busy shared machine alone makes commands late.
        pytest.skip("every set answered; stale ticks are attributable only with SCHED_FIFO (chrt, root)")
    for key in ("stale_ticks", "fallback_ticks"):
        grew = int(c1[key]) - int(c0[key])
        assert grew == 0, f"{key} grew by {grew} during {n} parameter sets ({c0} -> {c1})"


BIG = 2**40
NAN = float("nan")
# (node, parameter, refused value, what the reason must name)
BAD_VALUES = [
    ("/sim", "command_timeout_ticks", -1, "command_timeout_ticks"),
    ("/sim", "command_timeout_ticks", 0, "command_timeout_ticks"),
    ("/sim", "command_timeout_ticks", BIG, "command_timeout_ticks"),
    ("/sim", "command_timeout_ticks", "three", "command_timeout_ticks"),
    ("/sim", "fallback_damping", -1.0, "fallback_damping"),
    ("/sim", "fallback_damping", NAN, "fallback_damping"),
    ("/sim", "fallback_damping", "x", "fallback_damping"),
    ("/sim", "fallback", "brake", "fallback"),
    ("/sim", "fallback", 3, "fallback"),
    ("/sim", "active_controller", 5, "active_controller"),
    ("/sim", "failover", NAN, "failover"),
    ("/lqr", "r", -1.0, "r"),
    ("/lqr", "r", 0.0, "r"),
    ("/lqr", "r", NAN, "r"),
    ("/lqr", "r", "one", "r"),
    ("/lqr", "torque_limit_nm", -1.0, "torque_limit_nm"),
    ("/gains", "k", [NAN, 1.0], "k"),
    ("/gains", "k", [BIG * 1.0, math.inf], "k"),
    ("/gains", "k", "x", "k"),
]


def _names(reason: str, param: str) -> bool:
    """`param` appears in `reason` as a word of its own (so a one-letter name
    like `r` is not "found" inside another word)."""
    import re

    return re.search(rf"(?<![A-Za-z0-9_]){re.escape(param)}(?![A-Za-z0-9_])", reason) is not None


def test_bad_parameter_values_are_refused_with_a_reason_naming_the_parameter(stack, ros):
    stack.controller("lqr")
    stack.controller("gains")
    stack.sim("--active", "lqr")
    wait_in_charge(ros, "lqr")
    before = {(node, name): ros.get_param(node, name) for node, name, _, _ in BAD_VALUES}
    problems = []
    for node, name, value, needle in BAD_VALUES:
        res = ros.set_param(node, name, value)
        reason = str(res.reason)
        print(f"{node} {name} := {value!r}: successful={res.successful} reason={reason!r}")
        if res.successful:
            problems.append(f"{node} {name} := {value!r} was accepted")
        elif not reason.strip() or not _names(reason, needle):
            problems.append(f"{node} {name} := {value!r}: reason {reason!r} does not name {needle!r}")
    for (node, name), old in before.items():
        now = ros.get_param(node, name)
        if now != old and not (isinstance(old, float) and math.isnan(old) and math.isnan(now)):
            problems.append(f"{node} {name} changed {old!r} -> {now!r} after refused sets")
    assert not problems, "\n".join(problems)
    # The nodes are still in business.
    assert ros.set_param("/sim", "command_timeout_ticks", 4).successful
    assert ros.get_param("/sim", "command_timeout_ticks") == 4


# -- a billion laughs ---------------------------------------------------------------


def billion_laughs(levels: int = 9) -> str:
    """A YAML whose 9 anchors expand to 9^9 (387 million) strings."""
    lines = ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    prev = "a"
    for c in "bcdefghijklmnop"[: levels - 1]:
        lines.append(f"{c}: &{c} [" + ",".join([f"*{prev}"] * 9) + "]")
        prev = c
    lines += ["/**:", "  ros__parameters:", f"    joint_name: *{prev}", ""]
    return "\n".join(lines)


@pytest.mark.parametrize("exe,args", [("sim_node", []), ("controller_node", ["--law", "lqr"])])
def test_billion_laughs_params_file_is_refused_with_one_line(stack, tmp_path, exe, args):
    path = tmp_path / "laughs.yaml"
    path.write_text(billion_laughs())
    # 10 s guards against a hang; it is not a speed requirement.
    p = stack.run(exe, exe, *args, "--params-file", path, timeout=10.0)
    lines = [ln for ln in p.stdout_lines() + p.stderr_lines() if ln.strip()]
    assert p.returncode == 2, f"{exe} exited {p.returncode}: {lines[-5:]}"
    assert len(lines) == 1, "expected one line, got:\n" + "\n".join(lines[:10])
    assert lines[0].startswith(f"{exe}: error: ") and str(path) in lines[0], lines[0]


# -- a frozen controller --------------------------------------------------------------


def proc_state(pid: int) -> str:
    """The state letter of /proc/<pid>/stat (T: stopped)."""
    stat = open(f"/proc/{pid}/stat").read()
    return stat[stat.rfind(")") + 2]


def test_frozen_controller_is_lost_on_the_third_stale_tick_and_failover_takes_the_next(stack, ros, tmp_path):
    log = tmp_path / "ticks.csv"
    lqr = start_rt(stack, "lqr", "controller_node", "--law", "lqr")
    start_rt(stack, "gains", "controller_node", "--law", "gains")
    sim = start_rt(stack, "sim", "sim_node", "--active", "lqr", "--failover", "gains",
                   "--command-timeout-ticks", TIMEOUT_TICKS, "--latency-log", log)
    active = ros.record("/active_controller")
    diags = wait_in_charge(ros, "lqr")
    cmds = ros.record("/joint_command")
    assert wait_until(lambda: {controller_of(m) for m in cmds.msgs()} >= {"lqr", "gains"}, 10.0), "gains not heard"
    time.sleep(1.0)
    lqr.signal(signal.SIGSTOP)
    try:
        assert wait_until(lambda: active.msgs() and active.msgs()[-1].data == "gains", 5.0), [
            a.data for a in active.msgs()
        ]
        # Lost while frozen, not dead: the process is stopped, not gone.
        assert proc_state(lqr.pid) == "T", proc_state(lqr.pid)
        assert wait_until(
            lambda: any(
                (st := diag_status(d, "watchdog")) is not None
                and level(st) == 2
                and diag_values(d, "watchdog").get("lost_controller") == "lqr"
                for d in diags.msgs()
            ),
            5.0,
        ), "no ERROR naming lqr lost"
        time.sleep(1.0)
    finally:
        # A stopped RustDDS node does not come back after SIGCONT today: end it.
        lqr.kill()
    assert ros.get_param("/sim", "active_controller") == "gains"
    assert sim.stop(timeout=5.0) == 0, sim.output()[-2000:]
    with open(log) as f:
        sources = [row["source"] for row in csv.DictReader(f)]
    start = sources.index("active")  # lqr first in charge (ticks before: waiting for it, fallback)
    lost = sources.index("fallback", start)
    window = sources[lost - TIMEOUT_TICKS : lost + 2]
    print(f"lost at tick {lost}; sources {sources[lost - 5 : lost + 5]}")
    # active, stale (held) × 2, lost on the 3rd stale tick (fallback), failover's command next.
    assert window == ["active"] + ["held"] * (TIMEOUT_TICKS - 1) + ["fallback", "active"], window
    assert "fallback" not in sources[lost + 1 :], "gains lost control after the failover"
