"""Child processes of the tests, and where their binaries and logs live.

* :func:`bin_dir` / :func:`binary`: the workspace binaries, from
  ``STACK_BIN_DIR`` (default ``<repo>/target/release``). A missing binary
  skips the test, or fails it when ``STACK_REQUIRE_BINS`` is set (CI), so a
  build problem is never mistaken for a pass.
* :func:`log_dir`: ``STACK_LOG_DIR`` (default ``/tmp/stack-logs``), the root
  of every process log the harness writes.
* :class:`Proc`: the one wrapper for a child process. It runs in its own
  session, so its whole process group can be signalled and is always killed
  by :meth:`Proc.close`; its output goes to files (never to a pipe nobody
  reads, which would fill up and block it), and its stdin is /dev/null (or
  a file with the text given as `input`), never the test's terminal.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

REPO = Path(__file__).resolve().parents[2]


def bin_dir() -> Path:
    """Where the workspace binaries are: ``STACK_BIN_DIR`` or <repo>/target/release."""
    return Path(os.environ.get("STACK_BIN_DIR", REPO / "target" / "release"))


def missing_binary(path: Path) -> None:
    """Skip the running test for a binary that is not built, or fail it when
    ``STACK_REQUIRE_BINS`` is set. Outside pytest: FileNotFoundError."""
    msg = f"{path} is not built: run `cargo build --release --workspace` (or set STACK_BIN_DIR)"
    pytest = sys.modules.get("pytest")
    if pytest is None:
        raise FileNotFoundError(msg)
    if os.environ.get("STACK_REQUIRE_BINS"):
        pytest.fail(msg)
    pytest.skip(msg)


def binary(name: str) -> Path:
    """The path of workspace binary `name` (see :func:`missing_binary` when it is absent)."""
    p = bin_dir() / name
    if not p.is_file():
        missing_binary(p)
    return p


def log_dir() -> Path:
    """Root of the harness's process logs: ``STACK_LOG_DIR`` or /tmp/stack-logs."""
    return Path(os.environ.get("STACK_LOG_DIR", "/tmp/stack-logs"))


def _lines(path: Path | None, complete_only: bool) -> list[str]:
    if path is None:
        return []
    try:
        text = path.read_text(errors="replace")
    except OSError:
        return []
    lines = text.split("\n")
    # The last piece is either "" (text ended with a newline) or a line still
    # being written; the latter counts only once the writer is gone.
    last = lines.pop()
    if last and not complete_only:
        lines.append(last)
    return lines


class Proc:
    """A child process in a session of its own.

    Output: stdout and stderr go to ``<logdir>/<name>.log``; with
    ``separate_stderr`` stderr goes to ``<name>.stderr.log`` instead (for
    tests that tell the two apart). Input: /dev/null, or with `input` that
    text (kept as ``<name>.stdin``). With ``pipes`` stdin and stdout are
    pipes for the caller to talk to the child over (a request/reply agent),
    and stderr goes to ``<name>.log``.

    Signals go to the whole process group. :meth:`close` stops the process
    (SIGINT, then SIGKILL) and then kills whatever is left of its group:
    nothing a test started outlives it.
    """

    def __init__(
        self,
        name: str,
        args: list,
        env: dict[str, str],
        logdir: Path,
        *,
        separate_stderr: bool = False,
        pipes: bool = False,
        cwd: str | Path | None = None,
        input: str | None = None,
    ):
        if pipes and input is not None:
            raise ValueError("Proc: `input` is for a child without pipes")
        self.name = name
        self.args = [str(a) for a in args]
        logdir = Path(logdir)
        logdir.mkdir(parents=True, exist_ok=True)
        self.log_path = logdir / f"{name}.log"
        self.err_path = logdir / f"{name}.stderr.log" if separate_stderr and not pipes else None
        self._cursor = 0
        self._closed = False
        self._close_rc: int | None = None
        inp = None
        if input is not None:
            in_path = logdir / f"{name}.stdin"
            in_path.write_text(input)
            inp = open(in_path)
        out = open(self.log_path, "w")
        err = open(self.err_path, "w") if self.err_path else None
        try:
            if pipes:
                streams = dict(stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=out, text=True)
            else:
                streams = dict(stdin=inp or subprocess.DEVNULL, stdout=out, stderr=err or subprocess.STDOUT)
            self.proc = subprocess.Popen(self.args, env=env, cwd=cwd, start_new_session=True, **streams)
        finally:
            # The child has its own copies of the descriptors.
            out.close()
            if err:
                err.close()
            if inp:
                inp.close()
        self._pipes = pipes

    # -- state ------------------------------------------------------------------
    @property
    def pid(self) -> int:
        return self.proc.pid

    @property
    def returncode(self) -> int | None:
        return self.proc.poll()

    def alive(self) -> bool:
        return self.proc.poll() is None

    # -- signals and exit -----------------------------------------------------
    def signal(self, sig: int) -> None:
        """Send `sig` to the process group (if the process still runs)."""
        if self.alive():
            self._killpg(sig)

    def _killpg(self, sig: int) -> None:
        try:
            os.killpg(self.proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    def wait(self, timeout: float) -> int | None:
        """The exit code, or None if it still runs after `timeout` s."""
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None

    def wait_exit(self, timeout: float) -> int:
        """The exit code; TimeoutError if it still runs after `timeout` s."""
        rc = self.wait(timeout)
        if rc is None:
            raise TimeoutError(f"{self.name} ({' '.join(self.args[:3])}) still runs after {timeout} s")
        return rc

    def stop(self, timeout: float = 3.0) -> int | None:
        """SIGINT, then SIGKILL after `timeout`. Returns the exit code."""
        self.signal(signal.SIGINT)
        rc = self.wait(timeout)
        if rc is None:
            self.signal(signal.SIGKILL)
            rc = self.wait(5.0)
        return rc

    def kill(self) -> None:
        """SIGKILL (kill -9) the process group and reap the process."""
        self.signal(signal.SIGKILL)
        self.wait(5.0)

    def close(self, timeout: float = 2.0) -> int | None:
        """:meth:`stop`, then SIGKILL to what is left of the process group.
        Only the first call acts (later ones return its exit code): once the
        group is empty its id may be reused by an unrelated process."""
        if self._closed:
            return self._close_rc
        self._closed = True
        rc = self.stop(timeout)
        self._killpg(signal.SIGKILL)
        if self._pipes:
            for f in (self.proc.stdin, self.proc.stdout):
                try:
                    f.close()
                except OSError:
                    pass
        self._close_rc = rc
        return rc

    # -- output ---------------------------------------------------------------
    def output(self) -> str:
        """Everything it wrote so far (stdout, then stderr when separate)."""
        parts = []
        for p in (self.log_path, self.err_path):
            if p is not None:
                try:
                    parts.append(p.read_text(errors="replace"))
                except OSError:
                    pass
        return "".join(parts)

    def stdout(self) -> str:
        """Its stdout as written so far (with stderr too unless it is separate)."""
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def completed(self) -> subprocess.CompletedProcess:
        """Its exit code and output as ``subprocess.run`` reports them
        (``stderr`` is None when it is not separate: it is in ``stdout``)."""
        stderr = None
        if self.err_path is not None:
            try:
                stderr = self.err_path.read_text(errors="replace")
            except OSError:
                stderr = ""
        return subprocess.CompletedProcess(self.args, self.returncode, self.stdout(), stderr)

    def stdout_lines(self) -> list[str]:
        """Its complete stdout lines so far (with stderr too unless it is
        separate); a last line without a newline counts once it exited."""
        return _lines(self.log_path, complete_only=self.alive())

    def stderr_lines(self) -> list[str]:
        """Its stderr lines, as :meth:`stdout_lines` (all output when stderr is not separate)."""
        return _lines(self.err_path or self.log_path, complete_only=self.alive())

    def wait_line(self, match: str | Callable[[str], bool], timeout: float = 10.0) -> str:
        """The next stdout line (after the one the previous call returned) that
        starts with `match` (a str) or satisfies it (a callable). Fails the
        test with the output so far if none comes within `timeout` s or the
        process exits first."""
        check = (lambda s: s.startswith(match)) if isinstance(match, str) else match
        deadline = time.monotonic() + timeout
        while True:
            exited = not self.alive()
            lines = _lines(self.log_path, complete_only=not exited)
            for i in range(self._cursor, len(lines)):
                if check(lines[i]):
                    self._cursor = i + 1
                    return lines[i]
            self._cursor = max(self._cursor, len(lines))
            if exited:
                raise AssertionError(
                    f"{self.name} exited {self.returncode} before {match!r}; "
                    f"stdout={self.stdout_lines()[-10:]} stderr={self.stderr_lines()[-10:]}"
                )
            if time.monotonic() > deadline:
                raise AssertionError(
                    f"timeout waiting for {match!r} from {self.name} ({' '.join(self.args[:3])}); "
                    f"stdout={self.stdout_lines()[-10:]} stderr={self.stderr_lines()[-10:]}"
                )
            time.sleep(0.02)
