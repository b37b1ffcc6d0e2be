"""Many hosts: sim_node, controllers and an rclpy observer each in their own
network namespace, joined by veth pairs to a bridge (see harness/netns.py).
DDS discovery and the closed loop run across real (virtual) links, with no
loopback shortcut; then the active controller's cable is pulled and put back.

Needs root and `ip netns`; skipped with the reason otherwise. The long form
(an outage longer than the DDS participant lease) runs with STACK_LONG_TESTS=1
or `-m soak`.
"""

from __future__ import annotations

import os
import signal
import time

import pytest

from harness import controller_of, wait_until
from harness.netns import finite, stack_on_lab, unavailable_reason

# pytest-timeout (tests/pytest.ini: 180 s default) and our own SIGALRM deadline.
pytestmark = [pytest.mark.netns, pytest.mark.timeout(300)]

_reason = unavailable_reason()
if _reason:
    pytestmark.append(pytest.mark.skip(reason=f"multi-host tests: {_reason}"))

RATE = 30.0
TIMEOUT_TICKS = 3
LONG = os.environ.get("STACK_LONG_TESTS") == "1"



@pytest.fixture
def lab(request, require_bins):
    yield from stack_on_lab(request, ["sim", "ctl_a", "ctl_b", "obs"])


# -- analysis of what the observer recorded -------------------------------------


class Run:
    """States, commands and switches as the observer saw them."""

    def __init__(self, obs):
        self.states = [
            (s[0], s[1], float(s[4][0]), float(s[5][0]), float(s[6][0])) for s in obs.samples("/joint_states")
        ]  # (t, stamp_ns, theta, omega, effort)
        self.cmds: dict[tuple[str, int], float] = {}
        self.cmd_list = obs.samples("/joint_command")
        for c in self.cmd_list:
            if c[6]:
                self.cmds[(controller_of(c[2]), c[1])] = float(c[6][0])
        self.active = obs.samples("/active_controller")

    def sources(self, names=("lqr", "gains")) -> list[tuple[float, int, str]]:
        """For each state k+1 whose predecessor k was seen: who set the torque
        applied over tick k (the controller whose command for stamp k equals the
        effort; 'zero' for 0.0; 'held' if equal to the previous effort; '?')."""
        out = []
        for prev, cur in zip(self.states, self.states[1:]):
            eff = cur[4]
            src = "?"
            for n in names:
                if self.cmds.get((n, prev[1])) == eff:
                    src = n
                    break
            else:
                if eff == 0.0:
                    src = "zero"
                elif eff == prev[4]:
                    src = "held"
            out.append((cur[0], cur[1], src))
        return out


def diag(obs, status: str) -> dict:
    d = obs.last_diag()
    return d.get(status, [None, "", {}])


def heard(obs, name: str) -> int:
    return int(diag(obs, "commands")[2].get(f"heard_{name}", "0"))


def start_hosts(stack, lab, *sim_args):
    sim = lab.start(stack, "sim", "sim", "sim_node", "--active", "lqr", "--initial-angle-rad", "0.1",
                    "--command-timeout-ticks", TIMEOUT_TICKS, *sim_args)
    a = lab.start(stack, "ctl_a", "lqr", "controller_node", "--law", "lqr")
    b = lab.start(stack, "ctl_b", "gains", "controller_node", "--law", "gains")
    obs = lab.ros(stack, "obs")
    for t in ("/joint_states", "/joint_command", "/active_controller", "/diagnostics"):
        obs.record(t)
    # Discovery across the bridge: the sim hears both controllers, the observer
    # hears the sim and sees the whole graph.
    assert wait_until(lambda: heard(obs, "lqr") > 30 and heard(obs, "gains") > 30, 30, 0.2), (
        f"no closed loop across hosts: {obs.last_diag()}"
    )
    return sim, a, b, obs


def assert_closed_loop_by(run: Run, name: str, since: float, min_ticks: int = 20) -> None:
    srcs = [s for s in run.sources() if s[0] >= since]
    by = [s for s in srcs if s[2] == name]
    assert len(srcs) >= min_ticks, f"only {len(srcs)} states since {since}"
    # Deadline misses (held ticks) happen on a loaded 2-core box; a controller
    # in charge sets the torque in the large majority of ticks.
    assert len(by) >= 0.8 * len(srcs), f"{name} set the torque in {len(by)}/{len(srcs)} ticks: {srcs[-40:]}"


def test_closed_loop_across_hosts_failover_and_recovery(lab):
    stack, lab = lab
    sim, a, b, obs = start_hosts(stack, lab, "--failover", "gains")
    nodes = obs.node_names()
    assert {"sim", "lqr", "gains"} <= set(nodes), nodes

    time.sleep(3.0)  # lqr settles the initial 0.1 rad over the links
    run = Run(obs)
    assert_closed_loop_by(run, "lqr", since=run.states[0][0] + 1.0)
    assert abs(run.states[-1][2]) < 0.03, f"lqr did not bring θ back across hosts: {run.states[-1]}"

    # Pull ctl_a's cable at the switch.
    t_cut = time.monotonic()
    lab.cut("ctl_a")
    assert wait_until(lambda: obs.samples("/active_controller")[-1][1] == "gains", 5, 0.05), (
        f"no failover to gains: {obs.samples('/active_controller')} {obs.last_diag()}"
    )
    t_failover = obs.samples("/active_controller")[-1][0]
    # Watchdog: lqr lost after TIMEOUT_TICKS stale ticks, gains in the next tick.
    # Wall-clock bound kept loose (2-core CI shared with builds): behaviour first.
    assert t_failover - t_cut < (TIMEOUT_TICKS + 2) / RATE + 1.5, f"failover took {t_failover - t_cut:.3f} s"
    # /diagnostics is 1 Hz: the first one published after the failover says so.
    assert wait_until(lambda: diag(obs, "watchdog")[2].get("lost_controller") == "lqr", 3.0, 0.05), \
        diag(obs, "watchdog")[2]
    wd = diag(obs, "watchdog")[2]
    assert wd.get("lost_controller") == "lqr" and int(wd.get("lost_events", 0)) >= 1, wd

    time.sleep(2.5)  # lqr now silent for longer than the switch window (0.5 s) and the watchdog
    run = Run(obs)
    after = [s for s in run.sources() if s[0] > t_cut]
    # Between the last tick lqr set and the first tick gains set there are only
    # held / fallback ticks, at most TIMEOUT_TICKS + a couple (the tick that
    # detected the loss and the boundary where the switch flipped).
    first_gains = next(i for i, s in enumerate(after) if s[2] == "gains")
    gap = [s for s in after[:first_gains] if s[2] != "lqr"]
    print(f"link cut -> failover to gains after {t_failover - t_cut:.3f} s; {len(gap)} ticks held/fallback "
          f"between the last lqr tick and the first gains tick")
    assert len(gap) <= TIMEOUT_TICKS + 3, f"{len(gap)} ticks without a controller: {after[:first_gains + 1]}"
    assert all(s[2] in ("held", "zero", "lqr") for s in after[:first_gains]), after[: first_gains + 1]
    assert_closed_loop_by(run, "gains", since=t_failover + 0.5)
    peak = max(abs(s[2]) for s in run.states if s[0] > t_cut)
    assert peak < 0.05, f"the pendulum moved {peak:.3f} rad during the failover"

    # While lqr is unreachable a switch back to it is refused, with the reason.
    ok, reason = obs.set_param("sim", "active_controller", "lqr")
    assert not ok and "silent" in reason, (ok, reason)
    assert obs.samples("/active_controller")[-1][1] == "gains"

    # Put the cable back: discovery recovers, the sim hears lqr again, and it
    # can be made active again.
    n0 = heard(obs, "lqr")
    lab.restore("ctl_a")
    t_restore = time.monotonic()
    assert wait_until(lambda: heard(obs, "lqr") > n0 + 30, 30, 0.2), f"lqr not heard again: {obs.last_diag()}"
    print(f"link restored -> sim hears lqr again (30+ commands) after {time.monotonic() - t_restore:.2f} s")
    ok, reason = obs.set_param("sim", "active_controller", "lqr")
    assert ok, reason
    assert wait_until(lambda: obs.samples("/active_controller")[-1][1] == "lqr", 5, 0.05)
    t_back = obs.samples("/active_controller")[-1][0]
    time.sleep(2.0)
    run = Run(obs)
    assert_closed_loop_by(run, "lqr", since=t_back + 0.5)
    wd = diag(obs, "watchdog")
    assert wd[2].get("state") == "ok" and wd[2].get("active_controller") == "lqr", wd
    assert all(finite(c[6]) and finite(c[5]) for c in run.cmd_list), "a controller published a non-finite command"
    assert sim.alive() and a.alive() and b.alive(), stack.logs()


def test_link_cut_without_failover_applies_fallback_then_resumes(lab):
    stack, lab = lab
    sim, a, b, obs = start_hosts(stack, lab)
    time.sleep(2.0)

    t_cut = time.monotonic()
    lab.cut("ctl_a")

    def lost() -> bool:
        level, msg, vals = diag(obs, "watchdog")
        return level == 2 and vals.get("state") == "lost" and "lqr" in msg

    assert wait_until(lost, 5, 0.05), f"no ERROR naming lqr: {obs.last_diag()}"
    t_lost = next(d[0] for d in obs.samples("/diagnostics") if d[0] > t_cut and d[1]["watchdog"][0] == 2)
    print(f"link cut -> ERROR 'lqr lost' on /diagnostics after {t_lost - t_cut:.3f} s")
    assert t_lost - t_cut < (TIMEOUT_TICKS + 2) / RATE + 1.5, f"lost after {t_lost - t_cut:.3f} s"
    time.sleep(1.5)
    run = Run(obs)
    after = [s for s in run.sources() if s[0] > t_lost + 0.1]
    assert after and all(s[2] == "zero" for s in after), f"fallback 'zero' not applied: {after[:10]}"
    # /active_controller stays truthful: lqr is still the one in charge (lost).
    assert obs.samples("/active_controller")[-1][1] == "lqr"

    lab.restore("ctl_a")

    def recovered() -> bool:
        vals = diag(obs, "watchdog")[2]
        return vals.get("state") == "ok" and vals.get("active_controller") == "lqr"

    t_restore = time.monotonic()
    assert wait_until(recovered, 30, 0.1), f"lqr did not resume: {obs.last_diag()}"
    t_ok = time.monotonic()
    print(f"link restored -> lqr back in charge (watchdog ok) after {t_ok - t_restore:.2f} s")
    time.sleep(2.0)
    run = Run(obs)
    assert_closed_loop_by(run, "lqr", since=t_ok + 0.3)
    assert sim.alive() and a.alive() and b.alive(), stack.logs()


@pytest.mark.soak
@pytest.mark.timeout(600)
@pytest.mark.skipif(not LONG, reason="long form: STACK_LONG_TESTS=1")
def test_outage_longer_than_the_participant_lease_recovers(lab):
    """A 75 s outage: longer than any participant lease in play (our nodes'
    6 s default, RustDDS's own 50 s, Fast DDS's 20 s), so both sides drop
    each other from discovery and must rediscover when the link returns."""
    stack, lab = lab
    sim, a, b, obs = start_hosts(stack, lab, "--failover", "gains")
    lab.cut("ctl_a")
    assert wait_until(lambda: obs.samples("/active_controller")[-1][1] == "gains", 5, 0.05)
    time.sleep(75)
    n0 = heard(obs, "lqr")
    n_cmd = len(obs.samples("/joint_command"))
    lab.restore("ctl_a")
    t_restore = time.monotonic()
    ok = wait_until(lambda: heard(obs, "lqr") > n0 + 30, 120, 0.5)
    lqr_seen = [c for c in obs.samples("/joint_command", n_cmd) if c[2] == "lqr"]
    assert ok, (
        f"sim did not rediscover lqr within 120 s of the link returning (heard_lqr {n0} -> {heard(obs, 'lqr')}); "
        f"meanwhile the rclpy observer (Fast DDS) sees nodes {obs.node_names()} and received "
        f"{len(lqr_seen)} lqr commands since the restore; lqr alive: {a.alive()}")
    print(f"rediscovered after {time.monotonic() - t_restore:.1f} s")
    ok, reason = obs.set_param("sim", "active_controller", "lqr")
    assert ok, reason
    assert wait_until(lambda: diag(obs, "watchdog")[2].get("active_controller") == "lqr"
                      and diag(obs, "watchdog")[2].get("state") == "ok", 10, 0.1)
    assert sim.alive() and a.alive() and b.alive()
