"""Node lifecycle and tooling around the loop: clean shutdown, params files,
services under full-speed lockstep, and a real run recorded and plotted."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path

import pytest

from harness import binary, wait_until


def sched_of_threads(pid: int) -> dict[str, tuple[int, int]]:
    """Each thread's (policy, rt_priority) from /proc (proc(5): fields 41, 40)."""
    out = {}
    for t in Path(f"/proc/{pid}/task").iterdir():
        stat = (t / "stat").read_text()
        f = stat[stat.rindex(")") + 2:].split()
        out[f"{(t / 'comm').read_text().strip()}/{t.name}"] = (int(f[41 - 3]), int(f[40 - 3]))
    return out


def test_sigint_and_sigterm_stop_every_node_within_a_second_with_exit_0(stack, ros):
    c = stack.controller("gains")
    s = stack.sim("--active", "gains")
    assert wait_until(lambda: len(ros.record("/joint_command").msgs()) > 10, 15.0)
    for proc, sig in ((s, signal.SIGTERM), (c, signal.SIGINT)):
        t0 = time.monotonic()
        proc.signal(sig)
        rc = proc.wait(5.0)
        took = time.monotonic() - t0
        assert rc == 0, f"{proc.name} exited {rc}\n{proc.output()}"
        assert took < 1.0, f"{proc.name} took {took:.2f} s to stop"


def test_params_file_is_read_and_served(stack, ros, tmp_path):
    p = tmp_path / "params.yaml"
    p.write_text(
        "sim:\n  ros__parameters:\n    rate_hz: 50.0\n    substeps: 10\n    command_timeout_ticks: 5\n"
        "stiff:\n  ros__parameters:\n    k: [400.0, 30.0]\n"
    )
    stack.controller("gains", "--params-file", p, name="stiff")
    stack.sim("--params-file", p, "--active", "stiff")
    assert ros.get_param("/sim", "rate_hz") == 50.0
    assert ros.get_param("/sim", "substeps") == 10
    assert ros.get_param("/sim", "command_timeout_ticks") == 5
    assert ros.get_param("/stiff", "k") == [400.0, 30.0]
    states = ros.record("/joint_states")
    assert wait_until(lambda: len(states.msgs()) > 30, 10.0)
    st = [s.msg.header.stamp for s in states.snapshot()[-10:]]
    ns = [t.sec * 1_000_000_000 + t.nanosec for t in st]
    assert all(b - a == 20_000_000 for a, b in zip(ns, ns[1:])), ns  # 50 Hz grid


def test_bad_config_exits_2_with_one_line(stack, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("sim: [oops\n")
    cases = [
        (["sim_node", "--erp", "1.5"], "erp"),
        (["sim_node", "--params-file", str(bad)], "malformed"),
        (["controller_node", "--law", "pid"], "pid"),
        (["sim_node", "--thread-priority", "100"], "thread_priority"),
        (["controller_node", "--law", "lqr", "--ros-args", "-p", "thread_priority:=-1"], "thread_priority"),
    ]
    for args, needle in cases:
        r = stack.run(args[0], args[0], *args[1:], timeout=20).completed()
        assert r.returncode == 2, (args, r.returncode, r.stderr)
        lines = [l for l in r.stderr.splitlines() if l.strip()]
        assert len(lines) == 1 and needle in lines[0], (args, r.stderr)


def test_services_and_parameters_answer_while_lockstep_runs_flat_out(stack, ros):
    stack.controller("gains")
    sim = stack.sim("--mode", "lockstep", "--active", "gains")  # no duration: runs until stopped
    clock = ros.record("/clock")
    assert wait_until(lambda: len(clock.msgs()) > 100, 15.0), "lockstep did not start"
    # The first call also discovers the parameter services: not timed.
    assert ros.get_param("/sim", "active_controller") == "gains"
    for _ in range(5):
        t0 = time.monotonic()
        assert ros.get_param("/sim", "active_controller") == "gains"
        assert time.monotonic() - t0 < 2.0
    # Likewise the first service call discovers /sim/pause (resuming a running sim is a no-op).
    assert ros.call("/sim/pause", "std_srvs/srv/SetBool", data=False).success
    t0 = time.monotonic()
    r = ros.call("/sim/pause", "std_srvs/srv/SetBool", data=True)
    assert r.success and time.monotonic() - t0 < 2.0
    time.sleep(0.3)
    n = len(clock.msgs())
    time.sleep(0.5)
    assert len(clock.msgs()) == n, "/clock advanced while paused"
    assert ros.call("/sim/pause", "std_srvs/srv/SetBool", data=False).success
    assert wait_until(lambda: len(clock.msgs()) > n + 100, 5.0)
    assert sim.alive()


def test_a_real_lockstep_run_recorded_reads_back_and_plots(stack, ros, tmp_path):
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "run"
    stack.controller("gains")
    rec = stack.start("record", "record", "-o", bag)
    sim = stack.sim("--mode", "lockstep", "--active", "gains", "--duration", "3",
                    "--impulse-at", "0.5:2.0", "--real-time-factor", "4", "--wait-subscribers", "2")
    assert sim.wait(60.0) == 0, sim.output()
    time.sleep(0.5)
    assert rec.stop() == 0, rec.output()
    with AnyReader([bag]) as reader:
        counts = {c.topic: 0 for c in reader.connections}
        thetas = []
        for conn, _, raw in reader.messages():
            counts[conn.topic] += 1
            if conn.topic == "/joint_states":
                thetas.append(reader.deserialize(raw, conn.msgtype).position[0])
    assert counts["/joint_states"] >= 90, counts
    assert counts["/active_controller"] >= 1
    assert max(abs(t) for t in thetas) > 1e-4, "the scheduled impulse is in the bag"
    png = tmp_path / "run.png"
    r = stack.run("plot", "plot", bag, "--out", png, timeout=60).completed()
    assert r.returncode == 0, r.stderr
    assert png.stat().st_size > 10_000
    assert "gains" in r.stdout and "peak" in r.stdout, r.stdout


SCHED_FIFO = 1


HELPERS = ("sim-services", "sim-diagnostics", "ros-spinner")
# On the loop's path: the tick / main thread and the DDS event loop, which
# receives (and in the controller answers) each sample. Others (RustDDS's
# discovery thread; async-io's, started by whichever thread first needs it)
# inherit from whoever starts them and are not asserted.
LOOP_PATH = ("sim_node", "controller_node", "RustDDS Partici")


def test_thread_priority_puts_the_loop_threads_under_sched_fifo(stack, ros):
    """`thread_priority` (flag or `-p`) is set before the node starts a thread,
    so its threads, DDS ones included, run under SCHED_FIFO at that priority;
    the helpers off the loop's path (services, parameters, diagnostics) go
    back to the default scheduler. The loop closes as usual."""
    if os.geteuid() != 0:
        pytest.skip("setting SCHED_FIFO needs root here")
    c = stack.controller("gains", "--thread-priority", "11")
    s = stack.sim("--active", "gains", "--ros-args", "-p", "thread_priority:=10")
    cmds = ros.record("/joint_command")
    assert wait_until(lambda: len(cmds.msgs()) > 10, 15.0), stack.logs()[-3000:]
    for proc, prio in ((s, 10), (c, 11)):
        threads = sched_of_threads(proc.pid)
        assert len(threads) >= 4, threads
        kind = {n: n.split("/")[0] for n in threads}
        want = {n: (0, 0) if k in HELPERS else (SCHED_FIFO, prio)
                for n, k in kind.items() if k in HELPERS or k in LOOP_PATH}
        wrong = {n: threads[n] for n, v in want.items() if threads[n] != v}
        assert not wrong, f"{proc.name}: threads not as expected ({want}): {wrong}"
        assert {kind[n] for n in want} >= {"RustDDS Partici", "ros-spinner"}, threads
        assert "SCHED_FIFO" in proc.wait_line(lambda l: "thread_priority" in l, 5.0)


def test_a_refused_thread_priority_warns_and_runs_on_the_default_scheduler(stack, ros, request):
    """Without the right to real-time priority (an unprivileged user), the node
    says so in one warning and runs, and answers, on the default scheduler."""
    if os.geteuid() != 0:
        pytest.skip("needs root to start the node as another user")
    exe = binary("controller_node")
    drop = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups"]
    if subprocess.run([*drop, "test", "-x", str(exe)]).returncode != 0:
        # A checkout in a private directory (mktemp -d is mode 700): the
        # same binary, copied where that user may run it.
        shared = Path(tempfile.mkdtemp(prefix="stack-nobody-"))
        request.addfinalizer(lambda: shutil.rmtree(shared, ignore_errors=True))
        shared.chmod(0o755)
        exe = Path(shutil.copy2(exe, shared / "controller_node"))
        exe.chmod(0o755)
    c = stack.spawn("nobody", [*drop, exe, "--law", "gains", "--thread-priority", "30"])
    stack.sim("--active", "gains")
    line = c.wait_line(lambda l: "thread_priority" in l, 10.0)
    assert "refused" in line and "default scheduler" in line, line
    cmds = ros.record("/joint_command")
    assert wait_until(lambda: len(cmds.msgs()) > 10, 15.0), stack.logs()[-3000:]
    threads = sched_of_threads(c.pid)
    assert all(policy == 0 for policy, _ in threads.values()), threads
