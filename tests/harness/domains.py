"""ROS domains for tests: every test gets a ``ROS_DOMAIN_ID`` nobody else on
this host is using while it runs.

1..101 only: above that Fast DDS ports can collide with Linux ephemeral ports.
A domain is held by an ``flock`` on ``/tmp/stack-domains/<d>`` (shared with
every other process that uses this module, also other test sessions) and its
RTPS ports are probed free before it is handed out.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

LOCK_DIR = Path("/tmp/stack-domains")

_DOMAIN_LOCKS: dict[int, object] = {}


def dds_ports(domain: int, participants: int = 12) -> list[int]:
    """RTPS well-known ports (PB 7400, DG 250, PG 2, d0 0, d1 10, d2 1, d3 11):
    discovery and user multicast, then discovery and user unicast for
    participant ids 0..participants-1."""
    base = 7400 + 250 * domain
    ports = [base, base + 1]
    for pid in range(participants):
        ports += [base + 10 + 2 * pid, base + 11 + 2 * pid]
    return ports


def free_domain(lo: int = 1, hi: int = 101, attempts: int = 200) -> int:
    """A ROS_DOMAIN_ID in [lo, hi] whose RTPS ports nobody on this host holds
    right now (the multicast ports and participant 0's unicast ports of
    :func:`dds_ports`, probed by binding them without SO_REUSEADDR), also locked
    against other users of this function (flock on /tmp/stack-domains/<d>)
    until the process exits or :func:`release_domain`. Other test sessions on
    a shared machine pick domains without looking; this keeps our tests out
    of theirs (and theirs out of ours while our participants hold the ports)."""
    import fcntl
    import random
    import socket

    LOCK_DIR.mkdir(exist_ok=True)
    rng = random.Random(os.getpid() ^ time.time_ns())
    for _ in range(attempts):
        d = rng.randint(lo, hi)
        if d in _DOMAIN_LOCKS:
            continue
        f = open(LOCK_DIR / str(d), "w")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        busy = False
        for port in dds_ports(d, participants=1):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                s.bind(("0.0.0.0", port))
            except OSError:
                busy = True
            finally:
                s.close()
        if busy:
            f.close()
            continue
        _DOMAIN_LOCKS[d] = f
        return d
    raise RuntimeError(f"no free ROS domain in [{lo}, {hi}]")


def release_domain(d: int) -> None:
    """Give back a domain from :func:`free_domain` (unknown ones are ignored)."""
    f = _DOMAIN_LOCKS.pop(d, None)
    if f is not None:
        f.close()


def domain_id() -> int:
    """A free ROS_DOMAIN_ID for one test (see :func:`free_domain`); give it
    back with :func:`release_domain` (``Stack.close`` does)."""
    return free_domain()
