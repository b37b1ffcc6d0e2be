"""`cargo fuzz` (libFuzzer) on the CDR decoding of every message type the
stack accepts and on sim_node's / controller_node's validation of it
(fuzz/fuzz_targets/cdr_decode.rs), run for a bounded time by fuzz/run.sh.

Seeds are real rclpy serializations of the messages on the wire (valid
commands, states, impulses, service requests), so the fuzzer starts from
inputs that reach the validators' accept paths.

Runs when the fuzz target is already built, or with STACK_FUZZ=1 /
STACK_LONG_TESTS=1 (a cold sanitizer build of the dependency tree takes ~6
minutes on 2 cores); skipped, with the reason, when cargo-fuzz cannot be
installed. STACK_FUZZ_SECONDS sets the run time (default 30, capped at 60).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from harness import REPO

FUZZ = REPO / "fuzz"
TARGET_BIN = FUZZ / "target" / "x86_64-unknown-linux-gnu" / "release" / "cdr_decode"
SECONDS = min(60, int(os.environ.get("STACK_FUZZ_SECONDS", "30")))


def _seeds(corpus: Path) -> int:
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from std_srvs.srv import SetBool, Trigger

    msgs = []
    for frame, vel, eff in [("lqr", [], [2.5]), ("servo", [0.3], [10.0]), ("gains", [], [-1e3])]:
        m = JointState(name=["ankle"], velocity=vel, effort=eff)
        m.header.frame_id, m.header.stamp = frame, Time(sec=1, nanosec=33_333_333)
        msgs.append(m)
    st = JointState(name=["hip"], position=[0.1], velocity=[-0.2], effort=[0.0])
    st.header.stamp = Time(sec=5, nanosec=0)
    msgs.append(st)
    w = WrenchStamped()
    w.header.frame_id = "world"
    w.wrench.torque.x = 1.0
    msgs += [w, String(data="lqr"), Clock(clock=Time(sec=3, nanosec=7)),
             DiagnosticArray(status=[DiagnosticStatus(name="sim: loop", message="ok",
                                                      values=[KeyValue(key="ticks", value="42")])]),
             SetBool.Request(data=True), Trigger.Request()]
    for i, m in enumerate(msgs):
        (corpus / f"seed-{i:02d}").write_bytes(bytes(serialize_message(m)))
    return len(msgs)


@pytest.mark.timeout(SECONDS + 1900)  # a cold sanitizer build is the long part
def test_cargo_fuzz_cdr_decode_bounded(tmp_path):
    if shutil.which("cargo") is None:
        pytest.skip("cargo not on PATH: cannot build the fuzz target")
    wanted = os.environ.get("STACK_FUZZ") == "1" or os.environ.get("STACK_LONG_TESTS") == "1"
    if not (wanted or TARGET_BIN.is_file()):
        pytest.skip("fuzz target not built (cold sanitizer build ~6 min): run fuzz/run.sh once, "
                    "or set STACK_FUZZ=1 to build and run it here")
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    n_seeds = _seeds(corpus)
    # Build (install cargo-fuzz if needed) + run: bounded by the run time plus
    # a generous build allowance.
    r = subprocess.run([str(FUZZ / "run.sh"), str(SECONDS), str(corpus)], capture_output=True, text=True,
                       timeout=SECONDS + 1800, cwd=FUZZ)
    out = r.stdout + r.stderr
    if r.returncode == 77:
        pytest.skip(f"cargo-fuzz could not be installed: {out.strip().splitlines()[-1]}")
    tail = "\n".join(out.splitlines()[-40:])
    assert r.returncode == 0, f"fuzzer found a crash or failed (artifacts in fuzz/artifacts/cdr_decode/):\n{tail}"
    runs = re.search(r"Done (\d+) runs in (\d+) second", out)
    assert runs, f"no libFuzzer summary:\n{tail}"
    n, secs = int(runs.group(1)), int(runs.group(2))
    print(f"libFuzzer: {n} runs in {secs} s from {n_seeds} seeds, corpus now {len(list(corpus.iterdir()))} inputs")
    assert n > 1000 and secs <= 60 + 5, (n, secs)
