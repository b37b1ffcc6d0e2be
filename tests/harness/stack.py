"""The processes of one test, all on one ROS domain."""

from __future__ import annotations

import os
import time
from pathlib import Path

from .domains import domain_id, release_domain
from .procs import Proc, binary, log_dir


class Stack:
    """Starts ``sim_node`` / ``controller_node`` / ``record`` / any workspace
    binary as :class:`Proc` children on one ``ROS_DOMAIN_ID`` (its own from
    :func:`domain_id` unless `domain` is given), logging to one directory under
    :func:`log_dir`, and kills them all on :meth:`close` (pytest fixtures call
    it on teardown, also after a failure)."""

    def __init__(self, domain: int | None = None, logdir: Path | None = None):
        self._own_domain = domain is None
        self.domain = domain if domain is not None else domain_id()
        self.logdir = logdir or log_dir() / f"d{self.domain}-{os.getpid()}-{time.time_ns()}"
        self.procs: list[Proc] = []

    def env(self, extra: dict[str, str] | None = None) -> dict[str, str]:
        """The environment of its children: this process's, on the stack's domain."""
        e = dict(os.environ)
        e["ROS_DOMAIN_ID"] = str(self.domain)
        e.setdefault("ROS_DISTRO", "kilted")
        e.setdefault("RUST_LOG", "info,rustdds=error,ros2_client=error")
        if extra:
            e.update(extra)
        return e

    def _unique(self, name: str) -> str:
        # Each process has its own log file: a second "lqr" is "lqr-2".
        taken = {p.name for p in self.procs}
        if name not in taken:
            return name
        k = 2
        while f"{name}-{k}" in taken:
            k += 1
        return f"{name}-{k}"

    def spawn(self, name: str, argv: list, *, env: dict[str, str] | None = None, **kw) -> Proc:
        """Start any command line as one of the stack's children (keywords go
        to :class:`Proc`)."""
        p = Proc(self._unique(name), argv, self.env(env), self.logdir, **kw)
        self.procs.append(p)
        return p

    def start(self, name: str, exe: str, *args, env: dict[str, str] | None = None, separate_stderr: bool = False) -> Proc:
        """Start workspace binary `exe` with `args` (skips the test if it is not built)."""
        return self.spawn(name, [binary(exe), *args], env=env, separate_stderr=separate_stderr)

    def run(
        self,
        name: str,
        exe: str,
        *args,
        timeout: float = 30.0,
        env: dict[str, str] | None = None,
        input: str | None = None,
        grace: float = 2.0,
    ) -> Proc:
        """Run workspace binary `exe` to completion (stderr kept separate, stdin
        the text `input` or /dev/null) and return the finished :class:`Proc`
        (:meth:`Proc.completed` gives it as ``subprocess.run`` would). If it
        still runs after `timeout` s it is stopped (SIGINT, `grace` s to clean
        up, then SIGKILL) and TimeoutError raised with its output."""
        p = self.spawn(name, [binary(exe), *args], env=env, separate_stderr=True, input=input)
        finished = p.wait(timeout) is not None
        # Whatever it left in its process group is killed at once, not at the
        # stack's close, when the group's id may belong to another process.
        p.close(timeout=grace)
        if not finished:
            raise TimeoutError(f"{name}: {' '.join(p.args)} still ran after {timeout} s:\n{p.output()[-3000:]}")
        return p

    def sim(self, *args, name: str = "sim") -> Proc:
        return self.start(name, "sim_node", *args)

    def controller(self, law: str, *args, name: str | None = None) -> Proc:
        extra = ["--name", name] if name else []
        return self.start(name or law, "controller_node", "--law", law, *extra, *args)

    def close(self) -> None:
        for p in reversed(self.procs):
            p.close(timeout=2.0)
        if self._own_domain:
            release_domain(self.domain)

    def logs(self) -> str:
        return "\n".join(f"===== {p.name} ({' '.join(p.args)})\n{p.output()}" for p in self.procs)
