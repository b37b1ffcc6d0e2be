"""The lab tools on the two-link leg: a real lockstep run of `sim_node --scenario leg` under the
Rust `lqr`, recorded with `record`, plotted with `plot` (one θ and one torque panel per joint,
the MIMO theory per joint, the scheduled push on the top link inferred from the bag)."""

from __future__ import annotations

import re
import time


def test_a_recorded_leg_run_plots_per_joint_with_the_mimo_theory(stack, ros, tmp_path):
    bag = tmp_path / "leg"
    stack.controller("lqr", "--scenario", "leg")
    rec = stack.start("record", "record", "-o", bag)
    sim = stack.sim("--scenario", "leg", "--mode", "lockstep", "--active", "lqr", "--duration", "3",
                    "--impulse-at", "0.5:1.0", "--real-time-factor", "4", "--wait-subscribers", "2")
    assert sim.wait(60.0) == 0, sim.output()
    time.sleep(0.5)
    assert rec.stop() == 0, rec.output()
    png = tmp_path / "leg.png"
    r = stack.run("plot", "plot", bag, "--out", png, timeout=60).completed()
    assert r.returncode == 0, r.stderr
    assert png.stat().st_size > 10_000
    out = r.stdout
    assert "joints 'ankle', 'hip'" in out, out
    # The push scheduled on the top link (not published on /impulse) is found in the bag.
    m = re.search(r"impulse:\s+\+([0-9.]+) N·m for one tick at t = 0\.500 s .*inferred", out)
    assert m and abs(float(m.group(1)) - 1.0) < 0.05, out
    # One theory line with a deviation per joint, each a fraction of that joint's peak.
    rms = dict(re.findall(r"(ankle|hip) RMS ([0-9.e+-]+) rad", out))
    peaks = dict(re.findall(r"peak \|θ_(ankle|hip)\|: ([0-9.]+) rad", out))
    assert set(rms) == {"ankle", "hip"} and set(peaks) == {"ankle", "hip"}, out
    for j in ("ankle", "hip"):
        assert float(peaks[j]) > 1e-3, out
        # 30 Hz single step against the ZOH theory: ~7 % of the peak (README), far from 100 %.
        assert float(rms[j]) < 0.2 * float(peaks[j]), out
