"""Partition tolerance: the loop closes again after a network outage, short or
longer than the DDS participant lease, whichever side's link was cut.

Three hosts (network namespaces on one bridge, see harness/netns.py):

* ``sim``: sim_node (``--active lqr --failover gains``), the standby
  ``controller_node --law gains`` and an rclpy observer (Fast DDS);
* ``ctl``: ``controller_node --law lqr`` and a second rclpy observer;
* ``far``: a spare ``controller_node --law gains --name spare``, so that
  cutting the controller's link and cutting the sim's link are different
  partitions (the sim keeps ``far`` in the first, loses everyone in the second).

One outage: cut a link; the sim fails over to ``gains``, which holds the
pendulum; restore the link; ask the sim (from the observer beside it) to make
``lqr`` active every 0.1 s until it accepts. What must hold: the sim applies
``lqr``'s torque again within 2 s of the link returning and within 1 s of the
observer beside it (rclpy/Fast DDS) hearing ``lqr``; ``lqr`` then sets the
torque and holds the pendulum upright; no reader gets stale samples after the
recovery; the sim's 30 Hz tick grid holds during the outage (ticks counted by
the sim's /diagnostics, states seen by the observer beside it).

The default suite runs an outage longer than a short lease (``STACK_DDS_LEASE_S``)
on the controller's link and a 2 s outage on the sim's link. STACK_LONG_TESTS=1
(or ``-m soak``) adds the whole matrix (2 s and 10 s inside the lease, and longer
than the default lease, on both links), 10 repetitions of the short outage and
the memory of sim and controller across 20 outages longer than the lease.

Needs root and `ip netns`; skipped with the reason otherwise.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from harness import controller_of, wait_until
from harness.netns import finite, stack_on_lab, unavailable_reason

pytestmark = [pytest.mark.netns, pytest.mark.timeout(300)]
_reason = unavailable_reason()
if _reason:
    pytestmark.append(pytest.mark.skip(reason=f"multi-host tests: {_reason}"))

LONG = os.environ.get("STACK_LONG_TESTS") == "1"
long_test = [pytest.mark.soak, pytest.mark.skipif(not LONG, reason="long form: STACK_LONG_TESTS=1")]

RATE_HZ = 30.0  # the sim's default rate
TIMEOUT_TICKS = 3
DEFAULT_LEASE_S = 6.0  # msgs::context::DEFAULT_LEASE_S (STACK_DDS_LEASE_S unset)
ACCEPT_WITHIN_S = 2.0  # after the link returns
BEHIND_FAST_DDS_S = 1.0  # after the rclpy observer beside the sim hears lqr
STALE_AFTER_S = 0.5  # a command answering a state older than this is stale
SWITCH_FRESH_S = 0.5  # the sim switches only to a controller heard within this (sim_node SWITCH_RECENT_S)


@dataclass
class Hosts:
    stack: object
    lab: object
    sim: object
    lqr: object
    gains: object
    spare: object
    obs: object  # rclpy on the sim's host
    ctl_obs: object  # rclpy on the controller's host


def start(stack, lab, lease_s: float | None, monkeypatch) -> Hosts:
    if lease_s is None:
        monkeypatch.delenv("STACK_DDS_LEASE_S", raising=False)
    else:
        monkeypatch.setenv("STACK_DDS_LEASE_S", str(lease_s))
    sim = lab.start(stack, "sim", "sim", "sim_node", "--active", "lqr", "--failover", "gains",
                    "--initial-angle-rad", "0.05", "--command-timeout-ticks", TIMEOUT_TICKS)
    gains = lab.start(stack, "sim", "gains", "controller_node", "--law", "gains")
    lqr = lab.start(stack, "ctl", "lqr", "controller_node", "--law", "lqr")
    spare = lab.start(stack, "far", "spare", "controller_node", "--law", "gains", "--name", "spare")
    obs = lab.ros(stack, "sim", "observer")
    ctl_obs = lab.ros(stack, "ctl", "ctl_observer")
    for t in ("/joint_states", "/joint_command", "/active_controller", "/diagnostics"):
        obs.record(t)
    ctl_obs.record("/joint_states")
    h = Hosts(stack, lab, sim, lqr, gains, spare, obs, ctl_obs)
    assert wait_until(lambda: all(heard(obs, n) > 30 for n in ("lqr", "gains", "spare")), 40, 0.2), (
        f"no closed loop across hosts: {obs.last_diag()}")
    # A slow start on a loaded host can fail the sim over to gains before
    # lqr's first commands are in time: hand lqr the loop, as an operator would.
    def lqr_in_charge() -> bool:
        if in_charge(obs, "lqr"):
            return True
        obs.set_param("sim", "active_controller", "lqr")
        return wait_until(lambda: in_charge(obs, "lqr"), 2, 0.1)

    assert wait_until(lqr_in_charge, 15, 0.5), obs.last_diag()
    return h


# -- what the observer beside the sim sees ---------------------------------------


def diag(obs, status: str) -> dict:
    return obs.last_diag().get(status, [None, "", {}])[2]


def heard(obs, name: str) -> int:
    return int(diag(obs, "commands").get(f"heard_{name}", "0"))


def in_charge(obs, name: str) -> bool:
    wd = diag(obs, "watchdog")
    return wd.get("state") == "ok" and wd.get("active_controller") == name


def sources(states: list, cmds: dict) -> list[tuple[float, str]]:
    """For each state k+1 whose predecessor k was seen: who set the torque
    applied over tick k ('held' = the previous effort, 'zero', or '?')."""
    out = []
    for prev, cur in zip(states, states[1:]):
        eff = cur[3]
        src = next((n for n in ("lqr", "gains") if cmds.get((n, prev[1])) == eff), None)
        if src is None:
            src = "zero" if eff == 0.0 else "held" if eff == prev[3] else "?"
        out.append((cur[0], src))
    return out


class Seen:
    """States and commands the observer beside the sim recorded."""

    def __init__(self, obs):
        self.states = [(s[0], s[1], float(s[4][0]), float(s[6][0])) for s in obs.samples("/joint_states")]
        self.cmd_list = [c for c in obs.samples("/joint_command") if c[6]]
        self.cmds = {(controller_of(c[2]), c[1]): float(c[6][0]) for c in self.cmd_list}
        self.state_t = {s[1]: s[0] for s in self.states}

    def by(self, name: str, t0: float, t1: float) -> tuple[int, int]:
        """(ticks `name` set the torque, ticks) among the states received in [t0, t1]."""
        srcs = [s for s in sources(self.states, self.cmds) if t0 <= s[0] <= t1]
        return sum(1 for s in srcs if s[1] == name), len(srcs)

    def peak_rad(self, t0: float, t1: float) -> float:
        return max(abs(s[2]) for s in self.states if t0 <= s[0] <= t1)

    def first_cmd(self, name: str, after: float) -> float | None:
        return next((c[0] for c in self.cmd_list if controller_of(c[2]) == name and c[0] > after), None)

    def stale_cmds(self, name: str, after: float) -> list:
        """Commands of `name` received after `after` that answer a state the
        observer had received more than STALE_AFTER_S before the command."""
        return [(c[0], self.state_t[c[1]]) for c in self.cmd_list
                if controller_of(c[2]) == name and c[0] > after and c[1] in self.state_t
                and c[0] - self.state_t[c[1]] > STALE_AFTER_S]


def assert_held_by(seen: Seen, name: str, t0: float, t1: float, what: str) -> None:
    n, total = seen.by(name, t0, t1)
    assert total >= 0.8 * RATE_HZ * (t1 - t0), f"{what}: only {total} states in {t1 - t0:.1f} s"
    # Deadline misses (held ticks) happen on a loaded 2-core box; a controller
    # in charge sets the torque in the large majority of ticks.
    assert n >= 0.8 * total, f"{what}: {name} set the torque in {n}/{total} ticks"
    peak = seen.peak_rad(t0, t1)
    assert peak < 0.1, f"{what}: the pendulum reached {peak:.3f} rad"


def rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError(f"no VmRSS for {pid}")


# -- one outage --------------------------------------------------------------------


@dataclass
class Recovery:
    link: str
    outage_s: float
    accepted_s: float  # link up -> the sim applies a torque of lqr again
    fast_dds_s: float  # link up -> the observer beside the sim hears lqr
    ctl_side_s: float  # link up -> the observer beside lqr hears the sim

    def __str__(self) -> str:
        return (f"{self.link} link cut {self.outage_s:.0f} s: sim applies lqr {self.accepted_s:.2f} s after "
                f"link-up (Fast DDS beside it heard lqr at {self.fast_dds_s:.2f} s; beside lqr the sim was "
                f"heard at {self.ctl_side_s:.2f} s)")


def outage(h: Hosts, link: str, outage_s: float, check: bool = True) -> Recovery | None:
    """Cut `link` ("ctl" or "sim") for `outage_s`, check the standby held the
    pendulum and the tick grid held, bring lqr back and check it holds it.
    With `check` false only cut, restore and make lqr active again."""
    obs = h.obs
    assert in_charge(obs, "lqr"), obs.last_diag()
    n_states = len(h.ctl_obs.samples("/joint_states"))
    t_cut = time.monotonic()
    h.lab.cut(link)
    assert wait_until(lambda: diag(obs, "watchdog").get("active_controller") == "gains"
                      and diag(obs, "watchdog").get("state") == "ok", 5, 0.05), (
        f"no failover to gains after the {link} link was cut: {obs.last_diag()}")
    loop0, t0 = diag(obs, "loop"), time.monotonic()
    time.sleep(max(0.0, t_cut + outage_s - time.monotonic()))
    loop1, t1 = diag(obs, "loop"), time.monotonic()
    if outage_s > SWITCH_FRESH_S + 1.0:
        # Still cut: lqr cannot be made active (the sim has not heard it lately).
        ok, reason = obs.set_param("sim", "active_controller", "lqr")
        assert not ok and "silent" in reason, (ok, reason)

    h.lab.restore(link)
    t_up = time.monotonic()
    accepted, last = None, ""
    while time.monotonic() < t_up + 10:
        ok, last = obs.set_param("sim", "active_controller", "lqr")
        if ok:
            accepted = time.monotonic()
            break
        time.sleep(0.1)
    assert accepted is not None, f"the sim refused lqr 10 s after link-up: {last!r}; {obs.last_diag()}"
    assert wait_until(lambda: in_charge(obs, "lqr"), 3, 0.05), obs.last_diag()
    if not check:
        return None
    time.sleep(3.0)
    seen = Seen(obs)
    heard_fast_dds = seen.first_cmd("lqr", t_up)
    ctl_heard = next((s[0] for s in h.ctl_obs.samples("/joint_states", n_states) if s[0] > t_up), None)
    assert heard_fast_dds is not None and ctl_heard is not None, (
        f"after link-up the observer beside the sim heard lqr at {heard_fast_dds}, the one beside lqr heard the "
        f"sim at {ctl_heard} (link up at {t_up:.2f}; last lqr command seen at "
        f"{max((c[0] for c in seen.cmd_list if controller_of(c[2]) == 'lqr'), default=None)}, "
        f"last state beside lqr at {max((s[0] for s in h.ctl_obs.samples('/joint_states')), default=None)})")
    # The loop is closed again by lqr when the sim applies its torque: a
    # switch accepted from a command heard just before the cut does not count.
    back = next((t for t, src in sources(seen.states, seen.cmds) if t > t_up and src == "lqr"), None)
    assert back is not None, "the sim never applied a torque of lqr after link-up"
    r = Recovery(link, outage_s, back - t_up, heard_fast_dds - t_up, ctl_heard - t_up)
    print(r)

    # The tick grid held during the outage (the observer is beside the sim).
    ticks = int(loop1["ticks"]) - int(loop0["ticks"])
    overruns = int(loop1["overruns"]) - int(loop0["overruns"])
    print(f"  during the outage: {ticks} ticks in {t1 - t0:.1f} s, {overruns} overruns")
    assert ticks >= 0.9 * RATE_HZ * (t1 - t0) - 2 * RATE_HZ, f"{ticks} ticks in {t1 - t0:.1f} s"
    assert_held_by(seen, "gains", t_cut + 1.0, t_up, "during the outage")
    t_in = max(accepted, back)
    assert_held_by(seen, "lqr", t_in + 0.5, t_in + 2.0, "after the recovery")
    stale = seen.stale_cmds("lqr", t_in + 0.5)
    assert not stale, f"lqr answered {len(stale)} old states after the recovery: {stale[:5]}"
    assert all(finite(c[6]) for c in seen.cmd_list), "a controller published a non-finite command"

    assert r.accepted_s < ACCEPT_WITHIN_S, str(r)
    assert r.accepted_s - r.fast_dds_s < BEHIND_FAST_DDS_S, str(r)
    for p in (h.sim, h.lqr, h.gains, h.spare):
        assert p.alive(), h.stack.logs()
    return r


@pytest.fixture
def lab(request, require_bins):
    yield from stack_on_lab(request, ["sim", "ctl", "far"])


# (link, outage s, lease s or None for the default); "over" = longer than the lease.
DEFAULT_CASES = [
    pytest.param("ctl", 8.0, 2.0, id="ctl-8s-over-2s-lease"),
    pytest.param("sim", 2.0, None, id="sim-2s"),
]
LONG_CASES = [
    pytest.param(link, outage_s, lease_s, id=f"{link}-{name}",
                 marks=long_test)
    for link in ("ctl", "sim")
    for outage_s, lease_s, name in (
        (2.0, None, "2s"),
        (10.0, 30.0, "10s-inside-30s-lease"),
        (3 * DEFAULT_LEASE_S, None, "18s-over-default-lease"),
    )
    if not (link == "sim" and outage_s == 2.0)
]


@pytest.mark.parametrize("link,outage_s,lease_s", DEFAULT_CASES + LONG_CASES)
def test_outage_closes_the_loop_again(lab, monkeypatch, link, outage_s, lease_s):
    stack, lab = lab
    h = start(stack, lab, lease_s, monkeypatch)
    outage(h, link, outage_s)


@pytest.mark.timeout(600)
@pytest.mark.parametrize("link", [pytest.param(x, marks=long_test) for x in ("ctl", "sim")])
def test_short_outage_ten_times(lab, monkeypatch, link):
    stack, lab = lab
    h = start(stack, lab, None, monkeypatch)
    times = [outage(h, link, 2.0).accepted_s for _ in range(10)]
    print(f"{link} link, 10 x 2 s: lqr applied again after {', '.join(f'{t:.2f}' for t in times)} s")


@pytest.mark.timeout(900)
@long_test[0]
@long_test[1]
def test_memory_across_twenty_outages_longer_than_the_lease(lab, monkeypatch):
    stack, lab = lab
    h = start(stack, lab, 2.0, monkeypatch)
    rss = []
    # Recovery itself is checked by the tests above; this one measures memory.
    for i in range(20):
        outage(h, "ctl" if i % 2 == 0 else "sim", 7.0, check=False)
        time.sleep(1.0)
        rss.append((rss_kb(h.sim.pid), rss_kb(h.lqr.pid)))
        print("RSS kB (sim, lqr):", rss[-1])
    # The first outages warm caches and allocator arenas; from the 5th on the
    # resident size must stay flat (a per-outage leak of proxies or histories
    # would grow it every cycle).
    for who, k in (("sim", 0), ("lqr", 1)):
        base, end = rss[4][k], rss[-1][k]
        assert end - base < max(2048, 0.05 * base), f"{who} RSS grew {base} -> {end} kB over 15 outages: {rss}"
