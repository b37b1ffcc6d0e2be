"""Polling with a deadline (every wait in the tests has one), and a per-test
deadline where pytest-timeout is not loaded."""

from __future__ import annotations

import signal
import time
from typing import Callable

from .messages import diag_values


def wait_until(pred: Callable[[], bool], timeout: float, interval: float = 0.02) -> bool:
    """Poll `pred` until it is true or `timeout` s passed; its last value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(interval)
    return bool(pred())


def wait_in_charge(ros, name: str, timeout: float = 15.0):
    """A /diagnostics recorder of `ros`, once it shows `name` as the active
    controller with the watchdog ok (asserted within `timeout` s)."""
    diags = ros.record("/diagnostics")
    ok = wait_until(
        lambda: any(
            diag_values(d, "watchdog").get("state") == "ok"
            and diag_values(d, "watchdog").get("active_controller") == name
            for d in diags.msgs()
        ),
        timeout,
    )
    assert ok, f"{name} never in charge"
    return diags


def alarm_deadline(request, seconds: int):
    """A fixture body to ``yield from``: fail the test with TimeoutError after
    `seconds` (SIGALRM). pytest-timeout (CI's .venv, tests/pytest.ini) owns
    SIGALRM when loaded: then its per-test ``timeout`` marks apply and this
    fallback steps aside."""
    if request.config.pluginmanager.hasplugin("timeout"):
        yield
        return

    def boom(*_):
        raise TimeoutError(f"test exceeded its {seconds} s deadline")

    old = signal.signal(signal.SIGALRM, boom)
    signal.alarm(seconds)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)
