"""Several hosts on one machine: Linux network namespaces joined by veth pairs
to a bridge that lives in a namespace of its own.

    lab = Lab(["sim", "ctl_a", "ctl_b", "obs"])
    lab.start(stack, "sim", "sim", "sim_node", "--active", "lqr")   # runs inside host "sim"
    obs = lab.ros(stack, "obs")             # an rclpy node on host "obs"
    lab.cut("ctl_a"); lab.restore("ctl_a")  # unplug / replug its cable at the switch
    lab.close()                             # deletes every namespace it made

Every host gets ``lo`` and one ``eth0`` with an address in 10.213.<n>.0/24 and
a multicast route (224.0.0.0/4) on ``eth0``; the bridge has multicast snooping
off so SPDP multicast (239.255.0.1) floods to every port. Nothing is created
in, or routed to, the root namespace: all traffic stays inside the lab, and no
host can take a loopback shortcut to another.

Namespaces are named ``rlns<pid>x<k>-<host>``; :func:`cleanup_stale` deletes
those left behind by a process that no longer exists (a killed pytest run), and
only those.

:class:`RemoteRos` runs :class:`harness.Ros` in a child process that first
runs inside a host's namespace (``ip netns exec``) and answers calls over
its stdin/stdout, so a test can observe and drive the stack *from another host*.
"""

from __future__ import annotations

import itertools
import os
import shutil
import subprocess
from pathlib import Path

from .fuzzwire import finite  # noqa: F401  (re-exported: agent samples are repr strings)
from .procs import Proc, binary, log_dir
from .stack import Stack

PREFIX = "rlns"
_labs = itertools.count()


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    r = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=20)
    if check and r.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {r.stderr.strip() or r.stdout.strip()}")
    return r


def unavailable_reason() -> str | None:
    """Why the lab cannot run here, or None if it can."""
    if os.geteuid() != 0:
        return "needs root (ip netns add)"
    if shutil.which("ip") is None:
        return "iproute2 `ip` not found"
    probe = f"{PREFIX}{os.getpid()}probe"
    r = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if r.returncode != 0:
        return f"`ip netns add` failed: {r.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return None


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def cleanup_stale() -> list[str]:
    """Delete lab namespaces whose creating process is gone. Returns their names."""
    r = _ip("netns", "list", check=False)
    gone = []
    for line in r.stdout.splitlines():
        name = line.split()[0] if line.split() else ""
        if not name.startswith(PREFIX):
            continue
        digits = name[len(PREFIX):].split("x", 1)[0].split("probe", 1)[0]
        if digits.isdigit() and not _pid_alive(int(digits)):
            _ip("netns", "del", name, check=False)
            gone.append(name)
    return gone


class Lab:
    """Hosts (namespaces) on one bridge. Always call :meth:`close` (a fixture does)."""

    def __init__(self, hosts: list[str]):
        cleanup_stale()
        k = next(_labs)
        self.tag = f"{PREFIX}{os.getpid()}x{k}"
        self.subnet = 10 + (os.getpid() + k) % 240
        self.bridge_ns = f"{self.tag}-br"
        self.hosts: dict[str, str] = {}
        self.addr: dict[str, str] = {}
        self._port: dict[str, str] = {}
        self._made: list[str] = []
        self._remotes: list[RemoteRos] = []
        try:
            self._add_ns(self.bridge_ns)
            _ip("-n", self.bridge_ns, "link", "add", "br0", "type", "bridge")
            # Flood multicast to every port: no IGMP querier in here.
            _ip("-n", self.bridge_ns, "link", "set", "br0", "type", "bridge", "mcast_snooping", "0")
            _ip("-n", self.bridge_ns, "link", "set", "br0", "up")
            for i, h in enumerate(hosts):
                self.add_host(h, i)
        except BaseException:
            self.close()
            raise

    def _add_ns(self, name: str) -> None:
        _ip("netns", "add", name)
        self._made.append(name)
        _ip("-n", name, "link", "set", "lo", "up")

    def add_host(self, host: str, index: int) -> None:
        ns = f"{self.tag}-{host}"
        port = f"p{index}"
        self._add_ns(ns)
        # Create the pair inside the host, then move the far end to the bridge:
        # the root namespace never sees either end.
        _ip("-n", ns, "link", "add", "eth0", "type", "veth", "peer", "name", port)
        _ip("-n", ns, "link", "set", port, "netns", self.bridge_ns)
        addr = f"10.213.{self.subnet}.{10 + index}"
        _ip("-n", ns, "addr", "add", f"{addr}/24", "dev", "eth0")
        _ip("-n", ns, "link", "set", "eth0", "multicast", "on")
        _ip("-n", ns, "link", "set", "eth0", "up")
        _ip("-n", ns, "route", "add", "224.0.0.0/4", "dev", "eth0")
        _ip("-n", self.bridge_ns, "link", "set", port, "master", "br0")
        _ip("-n", self.bridge_ns, "link", "set", port, "up")
        self.hosts[host] = ns
        self.addr[host] = addr
        self._port[host] = port

    # -- processes -------------------------------------------------------------
    def prefix(self, host: str) -> list[str]:
        return ["ip", "netns", "exec", self.hosts[host]]

    def start(self, stack: Stack, host: str, name: str, exe: str, *args) -> Proc:
        """Start `exe` (a stack binary) inside `host`; `stack.close()` kills it."""
        return stack.spawn(name, [*self.prefix(host), binary(exe), *args])

    def ros(self, stack: Stack, host: str, name: str = "observer") -> "RemoteRos":
        """An rclpy node on `host`, on the stack's domain; closed by :meth:`close`."""
        r = RemoteRos(self.hosts[host], stack.domain, name, stack.logdir)
        self._remotes.append(r)
        return r

    # -- links -----------------------------------------------------------------
    def cut(self, host: str) -> None:
        """Unplug `host`'s cable at the switch (its own eth0 stays configured)."""
        _ip("-n", self.bridge_ns, "link", "set", self._port[host], "down")

    def restore(self, host: str) -> None:
        _ip("-n", self.bridge_ns, "link", "set", self._port[host], "up")

    def close(self) -> None:
        for r in self._remotes:
            r.close()
        self._remotes.clear()
        for ns in reversed(self._made):
            _ip("netns", "del", ns, check=False)
        self._made.clear()


def stack_on_lab(request, hosts: list[str]):
    """A fixture body to ``yield from``: yields ``(Stack, Lab(hosts))``, then
    closes both (also after a failure) and prints the stack's logs when the
    test failed."""
    stack = Stack()
    lab = Lab(hosts)
    try:
        yield stack, lab
    finally:
        stack.close()
        lab.close()
        rep = getattr(request.node, "rep_call", None)
        if rep is not None and rep.failed:
            print(f"\n--- logs (ROS_DOMAIN_ID={stack.domain}, lab {lab.tag}) ---\n{stack.logs()}")


# -- an rclpy node on another host ------------------------------------------------


def _convert(topic: str, t: float, m) -> list:
    """rclpy message -> plain JSON-able list."""
    if topic in ("/joint_states", "/joint_command"):
        return [
            t,
            m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec,
            m.header.frame_id,
            list(m.name),
            [repr(x) for x in m.position],  # repr keeps nan/inf through JSON
            [repr(x) for x in m.velocity],
            [repr(x) for x in m.effort],
        ]
    if topic == "/active_controller":
        return [t, m.data]
    if topic == "/diagnostics":
        out = {}
        for st in m.status:
            lvl = st.level
            lvl = lvl[0] if isinstance(lvl, (bytes, bytearray)) else int(lvl)
            out[st.name.split(": ", 1)[-1]] = [lvl, st.message, {kv.key: kv.value for kv in st.values}]
        return [t, out]
    return [t, repr(m)]


def _agent_main(domain: int, name: str) -> None:
    """Serve one JSON request per stdin line with one JSON reply line."""
    import json
    import sys

    from harness import Ros

    ros = Ros(domain, name=name)
    out = sys.stdout
    try:
        for line in sys.stdin:
            op, args = json.loads(line)
            try:
                if op == "close":
                    out.write(json.dumps(["ok", None]) + "\n")
                    out.flush()
                    return
                if op == "record":
                    ros.record(*args)
                    res = None
                elif op == "samples":
                    topic, start = args
                    res = [_convert(topic, s.t, s.msg) for s in ros.record(topic).snapshot()[start:]]
                elif op == "set_param":
                    r = ros.set_param(*args)
                    res = [bool(r.successful), str(r.reason)]
                elif op == "get_param":
                    res = ros.get_param(*args)
                elif op == "node_names":
                    res = ros.node_names()
                else:
                    raise ValueError(f"unknown op {op}")
                out.write(json.dumps(["ok", res]) + "\n")
            except Exception as e:  # noqa: BLE001 - report to the caller
                out.write(json.dumps(["err", f"{type(e).__name__}: {e}"]) + "\n")
            out.flush()
    finally:
        ros.close()


class RemoteRos:
    """`harness.Ros` on another host: ``ip netns exec NS python -m harness.netns
    agent ...`` driven over stdin/stdout, one JSON line each way. Sample times
    are the agent's ``time.monotonic()`` (CLOCK_MONOTONIC is not namespaced:
    the same clock as the test's)."""

    def __init__(self, ns: str, domain: int, name: str = "observer", logdir: Path | None = None):
        import sys

        tests_dir = str(Path(__file__).resolve().parents[1])
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (tests_dir, env.get("PYTHONPATH", "")) if p)
        env["ROS_DOMAIN_ID"] = str(domain)
        # Requests on its stdin, replies on its stdout, its stderr in the log.
        self.agent = Proc(
            f"agent-{name}",
            ["ip", "netns", "exec", ns, sys.executable, "-m", "harness.netns", "agent", str(domain), name],
            env,
            Path(logdir) if logdir else log_dir(),
            pipes=True,
            cwd=tests_dir,
        )
        self.proc = self.agent.proc
        self.log_path = self.agent.log_path
        self._closed = False

    def _call(self, op: str, *args, timeout: float = 30.0):
        import json
        import select

        if self.proc.poll() is not None:
            raise RuntimeError(f"remote rclpy agent exited with {self.proc.returncode}")
        self.proc.stdin.write(json.dumps([op, list(args)]) + "\n")
        self.proc.stdin.flush()
        r, _, _ = select.select([self.proc.stdout], [], [], timeout)
        if not r:
            raise TimeoutError(f"remote rclpy: {op} did not answer within {timeout} s")
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"remote rclpy agent died during {op}")
        kind, res = json.loads(line)
        if kind == "err":
            raise RuntimeError(f"remote rclpy {op}: {res}")
        return res

    def record(self, topic: str) -> None:
        self._call("record", topic)

    def samples(self, topic: str, start: int = 0) -> list:
        """Messages as lists: joint topics [t, stamp_ns, frame_id, names,
        positions, velocities, efforts] (floats as repr strings: use
        :func:`num`); /active_controller [t, data]; /diagnostics
        [t, {status suffix: [level, message, values]}]."""
        return self._call("samples", topic, start)

    def set_param(self, node: str, name: str, value, timeout: float = 10.0) -> tuple[bool, str]:
        ok, reason = self._call("set_param", node, name, value, timeout, timeout=timeout + 10)
        return ok, reason

    def get_param(self, node: str, name: str, timeout: float = 10.0):
        return self._call("get_param", node, name, timeout, timeout=timeout + 10)

    def node_names(self) -> list[str]:
        return self._call("node_names")

    def last_diag(self) -> dict:
        d = self.samples("/diagnostics")
        return d[-1][1] if d else {}

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self._call("close", timeout=5)
        except Exception:  # noqa: BLE001
            pass
        # It exits after "close"; whatever is left of its group is killed.
        self.agent.wait(5.0)
        self.agent.close()


def num(x: str) -> float:
    return float(x)


if __name__ == "__main__":
    import sys

    if len(sys.argv) == 4 and sys.argv[1] == "agent":
        _agent_main(int(sys.argv[2]), sys.argv[3])
    else:
        sys.exit("usage: python -m harness.netns agent DOMAIN NAME")

