"""Fixtures for the cross-process tests (all on the one harness in
``harness/``): every test gets its own ROS_DOMAIN_ID, its child processes are
killed on teardown (also when the test fails), and their logs are printed when
it fails. The markers are declared in pytest.ini."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from harness import Ros, Stack, binary  # noqa: E402

os.environ.setdefault("ROS_DISTRO", "kilted")


def pytest_collection_modifyitems(config, items):
    # Tests marked `disruptive` (a flood of ~15k malformed messages and garbage
    # datagrams from this process) run last, so a flood's after-effects cannot
    # skew the timing of other tests. (Slow matching seen after the flood was
    # measured before the RustDDS SPDP fix, third_party/PATCHES.md.)
    # The sort is stable: everything else keeps its order.
    items.sort(key=lambda it: it.get_closest_marker("disruptive") is not None)


@pytest.hookimpl(tryfirst=True, hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    setattr(item, "rep_" + rep.when, rep)


@pytest.fixture
def require_bins():
    """Skip (or fail, with STACK_REQUIRE_BINS) unless sim_node and controller_node are built."""
    for b in ("sim_node", "controller_node"):
        binary(b)


@pytest.fixture
def stack(request):
    # A binary it is asked to start that is not built skips (or fails) the test there.
    s = Stack()
    yield s
    s.close()
    rep = getattr(request.node, "rep_call", None)
    if rep is not None and rep.failed:
        print(f"\n--- logs of the stack (ROS_DOMAIN_ID={s.domain}) ---\n{s.logs()}")


@pytest.fixture
def ros_factory(stack):
    made: list[Ros] = []

    def make(**kw) -> Ros:
        r = Ros(stack.domain, name=kw.pop("name", f"harness{len(made)}"), **kw)
        made.append(r)
        return r

    yield make
    for r in made:
        r.close()


@pytest.fixture
def ros(ros_factory) -> Ros:
    return ros_factory()
