"""The `bench` command runs end to end and writes valid JSON (it does not judge the numbers:
benchmarks print numbers, tests do not time things).

* ``bench --quick`` completes (about a minute) and writes the keys issue 7 asks for;
* SIGINT stops it quickly, and none of its child processes survive.

The binaries are the harness's (``harness.binary``: ``$STACK_BIN_DIR``, default
``<repo>/target/release``); if ``bench`` is missing the tests are skipped, unless
``STACK_REQUIRE_BINS`` is set. bench runs as a child of the test's harness ``Stack``; the rclpy
controller runs on this interpreter (``sys.executable``), which has rclpy.
"""

from __future__ import annotations

import json
import signal
import sys
import time
from pathlib import Path


def _children_with(log_dir: str) -> list[str]:
    """Command lines of live children of the bench run using `log_dir` (bench marks them
    with STACK_BENCH_RUN=<log dir> in their environment)."""
    marker = f"STACK_BENCH_RUN={log_dir}".encode()
    found = []
    for p in Path("/proc").iterdir():
        if not p.name.isdigit():
            continue
        try:
            env = (p / "environ").read_bytes().split(b"\0")
            if marker not in env:
                continue
            stat = (p / "stat").read_text()
            if stat[stat.rfind(")") + 2] == "Z":
                continue  # a zombie is dead, only not yet reaped
            found.append((p / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace"))
        except OSError:
            continue
    return found


def test_quick_run_writes_valid_json(require_bins, stack, tmp_path):
    out = tmp_path / "results.json"
    logs = tmp_path / "logs"
    # On a timeout bench gets 15 s after SIGINT to stop the children it started.
    p = stack.run("bench", "bench", "--quick", "--out", out, "--no-readme",
                  "--python", sys.executable, "--log-dir", logs, timeout=150, grace=15).completed()
    assert p.returncode == 0, f"rc {p.returncode}\nstderr:\n{p.stderr[-4000:]}"
    r = json.loads(out.read_text())
    assert r["quick"] is True and r["errors"] == []
    assert r["machine"]["nproc"] >= 1 and r["machine"]["cpu_model"]
    for ctl in ("rust", "rclpy"):
        entries = {e["scenario"]: e for e in r[ctl]}
        assert {"30hz", "1khz"} <= entries.keys(), (ctl, list(entries))
        for e in entries.values():
            for k in ("rate_hz", "latency_us", "overruns", "stale", "samples", "lateness_us"):
                assert k in e, (ctl, e["scenario"], k)
            assert set(e["latency_us"]) >= {"p50", "p99", "p999", "max"}
            lat = e["latency_us"]
            if e["samples"]:
                assert 0 < lat["p50"] <= lat["p99"] <= lat["p999"] <= lat["max"]
        assert entries["30hz"]["rate_hz"] == 30 and entries["1khz"]["rate_hz"] == 1000
        # At 30 Hz the controller answers (the deadline is 16 ms): the loop works end to end.
        assert entries["30hz"]["samples"] > 0, entries["30hz"]
    assert "30hz" in r["ratio_p99_rclpy_over_rust"]
    ls = r["lockstep_ticks_per_s"]
    assert ls["dds"] > 0 and ls["in_process"] > 0
    assert set(r["ode_us_per_tick"]) == {"1", "10", "33"}
    assert all(v["mean_us"] > 0 for v in r["ode_us_per_tick"].values())
    assert {"30hz", "1khz"} <= set(r["resources"])
    assert r["max_sustained_rate_hz"]["probes"], "the rate search ran"
    viz = {e["scenario"]: e for e in r["viz"]}
    assert {"30hz", "1khz"} <= viz.keys() and all(e["samples"] > 0 for e in viz.values()), r["viz"]
    assert all(0 < e["latency_us"]["p50"] <= e["latency_us"]["p99"] <= e["latency_us"]["max"] for e in viz.values())
    assert "| rate | controller |" in p.stdout, "the table is printed"
    assert not _children_with(str(logs)), "children left running"


def test_sigint_stops_bench_and_its_children(require_bins, stack, tmp_path):
    logs = tmp_path / "logs"
    p = stack.start("bench", "bench", "--only", "1k", "--no-rclpy", "--segment-s", "30", "--out",
                    tmp_path / "r.json", "--no-readme", "--log-dir", logs, separate_stderr=True)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not any(
            "sim_node" in c for c in _children_with(str(logs))):
        time.sleep(0.1)
    assert any("sim_node" in c for c in _children_with(str(logs))), "sim never started"
    p.signal(signal.SIGINT)
    rc = p.wait(15)
    assert rc == 130, p.output()
    deadline = time.monotonic() + 5
    while _children_with(str(logs)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _children_with(str(logs)), _children_with(str(logs))
    assert not (tmp_path / "r.json").exists()


def test_robots_quick_run_measures_each_count_and_keeps_the_other_results(require_bins, stack, tmp_path):
    out = tmp_path / "results.json"
    logs = tmp_path / "logs"
    # The robots key is merged into an existing results file: the other keys stay.
    out.write_text(json.dumps({"rust": [{"scenario": "30hz"}], "robots": {"stale": True}}))
    readme = tmp_path / "README.md"
    readme.write_text("# bench\n\nkept text\n")
    p = stack.run("bench-robots", "bench", "--robots", "1,2", "--quick", "--robots-all", "--out", out,
                  "--readme", readme, "--log-dir", logs, timeout=150, grace=15).completed()
    assert p.returncode == 0, f"rc {p.returncode}\nstderr:\n{p.stderr[-4000:]}"
    r = json.loads(out.read_text())
    assert r["rust"] == [{"scenario": "30hz"}], "the other keys are kept"
    rb = r["robots"]
    assert rb["quick"] is True and rb["asked"] == [1, 2] and rb["rate_hz"] == 30
    runs = {e["n"]: e for e in rb["runs"]}
    assert set(runs) == {1, 2}, list(runs)
    for n, e in runs.items():
        assert e["error"] is None, e["error"]
        assert e["processes"] == 3 * n
        assert [x["namespace"] for x in e["robots"]] == [f"/robot{k}" for k in range(1, n + 1)]
        # Every robot's loop closed and its window was measured (how well it held is the
        # benchmark's business, not the test's).
        assert all(x["closed"] and x["ticks"] > 0 for x in e["robots"]), e["robots"]
        assert e["discovery_s"] is not None and e["discovery_s"] > 0
        assert e["held"] == (e["stale"] == 0 and e["overruns"] == 0)
        for kind in ("sim", "controller"):
            u = e[kind]
            assert u["processes"] == (n if kind == "sim" else 2 * n), (kind, u)
            assert u["rss_kb_max"] > 0 and u["threads_max"] >= 1 and u["fds_max"] > 0, (kind, u)
    assert rb["held_up_to"] in (None, 1, 2)
    text = readme.read_text()
    assert text.startswith("# bench\n\nkept text\n"), text[:200]
    assert "<!-- bench:robots:begin" in text and "| robots | held |" in text
    assert "| robots | held |" in p.stdout, "the table is printed"
    assert not _children_with(str(logs)), "children left running"


def test_robots_run_refuses_bad_counts_and_other_sections(require_bins, stack, tmp_path):
    for args in (["--robots", "0"], ["--robots", "40"], ["--robots", "1", "--only", "30,robots"]):
        p = stack.run("bench-bad", "bench", *args, "--out", tmp_path / "r.json", "--no-readme", timeout=30).completed()
        assert p.returncode == 1 and "--robots" in p.stderr, (args, p.returncode, p.stderr)
    assert not (tmp_path / "r.json").exists()


def test_sigint_stops_a_robots_run_and_all_its_children(require_bins, stack, tmp_path):
    logs = tmp_path / "logs"
    p = stack.start("bench", "bench", "--robots", "4", "--segment-s", "60", "--out", tmp_path / "r.json",
                    "--no-readme", "--log-dir", logs, separate_stderr=True)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and sum("sim_node" in c for c in _children_with(str(logs))) < 4:
        time.sleep(0.1)
    assert sum("sim_node" in c for c in _children_with(str(logs))) == 4, _children_with(str(logs))
    time.sleep(2.0)  # into the window
    p.signal(signal.SIGINT)
    rc = p.wait(15)
    assert rc == 130, p.output()
    deadline = time.monotonic() + 5
    while _children_with(str(logs)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _children_with(str(logs)), _children_with(str(logs))
    assert not (tmp_path / "r.json").exists()
