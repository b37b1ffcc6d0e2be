"""Helpers shared by test_msgs_interop.py and test_record.py.

Self-contained (does not depend on the lead's harness): unique ROS_DOMAIN_ID per test, Rust
binary lookup (STACK_BIN_DIR, default <repo>/target/release; skip when missing unless
STACK_REQUIRE_BINS is set), child processes that are always killed, and a private rclpy Context
per test so tests never share DDS state.
"""

from __future__ import annotations

import itertools
import os
import queue
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
_counter = itertools.count()


def unique_domain_id() -> int:
    """A ROS_DOMAIN_ID unique within this process (shared with the harness's counter when the
    harness is importable) and spread across processes. 1..101: above that, Fast DDS ports can
    collide with Linux ephemeral ports."""
    try:
        from harness import domain_id
    except ImportError:
        return 1 + (os.getpid() * 13 + next(_counter) * 7) % 101
    return domain_id()


def bin_path(name: str) -> Path:
    """Path of a workspace binary; skip (or fail when STACK_REQUIRE_BINS is set) if it is missing."""
    bin_dir = Path(os.environ.get("STACK_BIN_DIR", REPO / "target" / "release"))
    path = bin_dir / name
    if not path.is_file():
        msg = f"{path} not built (cargo build --release --workspace); set STACK_BIN_DIR to override"
        if os.environ.get("STACK_REQUIRE_BINS"):
            pytest.fail(msg)
        pytest.skip(msg)
    return path


class Child:
    """A subprocess whose stdout lines are collected by a thread; killed on close()."""

    def __init__(self, args: list[str], domain_id: int, env: dict[str, str] | None = None):
        full_env = dict(os.environ)
        full_env["ROS_DOMAIN_ID"] = str(domain_id)
        full_env.setdefault("RUST_LOG", "warn")
        if env:
            full_env.update(env)
        self.args = [str(a) for a in args]
        self.proc = subprocess.Popen(
            self.args,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=full_env,
            start_new_session=True,
        )
        self.lines: queue.Queue[str] = queue.Queue()
        self.all_lines: list[str] = []
        self.stderr_lines: list[str] = []
        threading.Thread(target=self._pump, args=(self.proc.stdout, True), daemon=True).start()
        threading.Thread(target=self._pump, args=(self.proc.stderr, False), daemon=True).start()

    def _pump(self, stream, is_stdout: bool) -> None:
        for line in stream:
            line = line.rstrip("\n")
            if is_stdout:
                self.all_lines.append(line)
                self.lines.put(line)
            else:
                self.stderr_lines.append(line)

    def wait_line(self, predicate, timeout: float = 10.0) -> str:
        """Wait for a stdout line matching predicate (a str prefix or a callable)."""
        deadline = time.monotonic() + timeout
        check = (lambda s: s.startswith(predicate)) if isinstance(predicate, str) else predicate
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise AssertionError(
                    f"timeout waiting for {predicate!r} from {self.args[:3]}; "
                    f"stdout={self.all_lines[-10:]} stderr={self.stderr_lines[-10:]}"
                )
            try:
                line = self.lines.get(timeout=min(remaining, 0.2))
            except queue.Empty:
                if self.proc.poll() is not None and self.lines.empty():
                    time.sleep(0.05)  # let the pump thread drain
                    if self.lines.empty():
                        raise AssertionError(
                            f"{self.args[:3]} exited {self.proc.returncode} before {predicate!r}; "
                            f"stdout={self.all_lines[-10:]} stderr={self.stderr_lines[-10:]}"
                        ) from None
                continue
            if check(line):
                return line

    def wait(self, timeout: float) -> int:
        return self.proc.wait(timeout=timeout)

    def signal(self, sig: int) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                pass


class Children:
    """Tracks children of one test; close_all() kills whatever is still running."""

    def __init__(self, domain_id: int):
        self.domain_id = domain_id
        self.children: list[Child] = []

    def start(self, args: list, env: dict[str, str] | None = None) -> Child:
        child = Child(args, self.domain_id, env)
        self.children.append(child)
        return child

    def close_all(self) -> None:
        for child in self.children:
            child.close()


class RclpyEnv:
    """A private rclpy Context + executor on one domain."""

    def __init__(self, domain_id: int):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes = []

    def node(self, name: str, **kwargs):
        from rclpy.node import Node

        node = Node(name, context=self.context, **kwargs)
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def spin_until(self, predicate, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return bool(predicate())

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        for node in self.nodes:
            try:
                self.executor.remove_node(node)
                node.destroy_node()
            except Exception:  # noqa: BLE001 - best-effort teardown
                pass
        self.executor.shutdown(timeout_sec=1.0)
        try:
            self.rclpy.shutdown(context=self.context)
        except Exception:  # noqa: BLE001
            pass


# Fixtures shared by test_msgs_interop.py and test_record.py (imported there).
@pytest.fixture
def domain():
    d = unique_domain_id()
    yield d
    try:
        from harness import release_domain
    except ImportError:
        return
    release_domain(d)


@pytest.fixture
def children(domain):
    c = Children(domain)
    yield c
    c.close_all()


@pytest.fixture
def ros(domain):
    env = RclpyEnv(domain)
    yield env
    env.close()
