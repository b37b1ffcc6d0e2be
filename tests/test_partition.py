"""Partition tolerance: an outage longer than the DDS participant lease.

Two hosts (network namespaces on one bridge, see harness/netns.py): the sim and
an rclpy observer on one, `controller_node --law lqr` on the other. The nodes
announce a 2 s lease (`STACK_DDS_LEASE_S`), so an 8 s cut of the controller's
link outlasts it on both sides: each drops the other as a lost participant.
After the link returns the sim must hear the controller again and hand it
back control, without any restart.

Needs root and `ip netns`; skipped with the reason otherwise.
"""

from __future__ import annotations

import time

import pytest

from harness import wait_until
from harness.netns import stack_on_lab, unavailable_reason

pytestmark = [pytest.mark.netns, pytest.mark.timeout(180)]
_reason = unavailable_reason()
if _reason:
    pytestmark.append(pytest.mark.skip(reason=f"multi-host tests: {_reason}"))

LEASE_S = 2.0
CUT_S = 8.0  # lease + the 2 s lease check of each side + margin


@pytest.fixture
def lab(request, require_bins, monkeypatch):
    monkeypatch.setenv("STACK_DDS_LEASE_S", str(LEASE_S))
    yield from stack_on_lab(request, ["sim", "ctl"])


def watchdog(obs) -> tuple[int | None, str, dict]:
    return obs.last_diag().get("watchdog", [None, "", {}])


def heard_lqr(obs) -> int:
    return int(obs.last_diag().get("commands", [None, "", {}])[2].get("heard_lqr", "0"))


def test_outage_longer_than_the_lease_closes_the_loop_again(lab):
    stack, lab = lab
    sim = lab.start(stack, "sim", "sim", "sim_node", "--active", "lqr", "--command-timeout-ticks", 3)
    ctl = lab.start(stack, "ctl", "lqr", "controller_node", "--law", "lqr")
    obs = lab.ros(stack, "sim")
    obs.record("/diagnostics")
    assert wait_until(lambda: heard_lqr(obs) > 30, 30, 0.2), f"no closed loop across hosts: {obs.last_diag()}"

    def in_charge() -> bool:
        vals = watchdog(obs)[2]
        return vals.get("state") == "ok" and vals.get("active_controller") == "lqr"

    assert wait_until(in_charge, 10, 0.1), obs.last_diag()
    lab.cut("ctl")
    assert wait_until(lambda: watchdog(obs)[2].get("state") == "lost", 5, 0.05), obs.last_diag()
    time.sleep(CUT_S)
    lab.restore("ctl")
    t_restore = time.monotonic()
    assert wait_until(in_charge, 10, 0.1), f"lqr not back in charge 10 s after the link returned: {obs.last_diag()}"
    print(f"link restored after {CUT_S:.0f} s (lease {LEASE_S:.0f} s) -> lqr in charge after "
          f"{time.monotonic() - t_restore:.2f} s")
    n = heard_lqr(obs)
    assert wait_until(lambda: heard_lqr(obs) > n + 30, 5, 0.1), "the sim does not keep hearing lqr"
    assert sim.alive() and ctl.alive(), stack.logs()
