"""rclpy harness for the stack's cross-process tests and tools.

* :func:`domain_id` gives every test its own ``ROS_DOMAIN_ID`` (1..101: above that
  Fast DDS ports can collide with Linux ephemeral ports).
* :class:`Stack` starts ``sim_node`` / ``controller_node`` / ``record`` as child
  processes in their own sessions and kills them all on ``close()`` (pytest
  fixtures call it on teardown, also after a failure).
* :class:`Ros` is a real rclpy node in a private ``Context`` on that domain,
  spun on a background thread: it records topics, publishes impulses and
  commands, and calls the parameter and std_srvs services -- the same calls
  ``ros2 param set`` / ``ros2 service call`` / ``ros2 topic echo`` make.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

REPO = Path(__file__).resolve().parents[2]


def domain_id() -> int:
    """A free ROS_DOMAIN_ID for one test (see :func:`free_domain`); give it
    back with :func:`release_domain` (``Stack.close`` does)."""
    return free_domain()


_DOMAIN_LOCKS: dict[int, object] = {}


def free_domain(lo: int = 1, hi: int = 101, attempts: int = 200) -> int:
    """A ROS_DOMAIN_ID in [lo, hi] whose RTPS ports nobody on this host holds
    right now (discovery multicast 7400+250·d and participant 0's unicast
    7410+250·d, probed by binding them without SO_REUSEADDR), also locked
    against other users of this function (flock on /tmp/stack-domains/<d>)
    until the process exits or :func:`release_domain`. Other test sessions on
    a shared machine pick domains without looking; this keeps our tests out
    of theirs (and theirs out of ours while our participants hold the ports)."""
    import fcntl
    import random
    import socket

    lockdir = Path("/tmp/stack-domains")
    lockdir.mkdir(exist_ok=True)
    rng = random.Random(os.getpid() ^ time.time_ns())
    for _ in range(attempts):
        d = rng.randint(lo, hi)
        if d in _DOMAIN_LOCKS:
            continue
        f = open(lockdir / str(d), "w")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        busy = False
        for port in (7400 + 250 * d, 7410 + 250 * d, 7411 + 250 * d):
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
    f = _DOMAIN_LOCKS.pop(d, None)
    if f is not None:
        f.close()


def bin_dir() -> Path:
    return Path(os.environ.get("STACK_BIN_DIR", REPO / "target" / "release"))


def binary(name: str) -> Path:
    p = bin_dir() / name
    if not p.is_file():
        raise FileNotFoundError(f"{p} is not built: run `cargo build --release --workspace`")
    return p


class Proc:
    """A child process with its stderr/stdout captured to files (never a pipe
    that could fill up and block it)."""

    def __init__(self, name: str, args: list[str], env: dict[str, str], logdir: Path):
        self.name = name
        self.args = [str(a) for a in args]
        logdir.mkdir(parents=True, exist_ok=True)
        self.log_path = logdir / f"{name}.log"
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen(
            self.args,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            env=env,
            start_new_session=True,
        )

    def alive(self) -> bool:
        return self.proc.poll() is None

    def signal(self, sig: int) -> None:
        if self.alive():
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                pass

    def wait(self, timeout: float) -> int | None:
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, timeout: float = 3.0) -> int | None:
        """SIGINT, then SIGKILL after `timeout`. Returns the exit code."""
        self.signal(signal.SIGINT)
        rc = self.wait(timeout)
        if rc is None:
            self.signal(signal.SIGKILL)
            rc = self.wait(5.0)
        self._log.flush()
        return rc

    def kill(self) -> None:
        self.signal(signal.SIGKILL)
        self.wait(5.0)

    def output(self) -> str:
        self._log.flush()
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""


class Stack:
    """The processes of one test, all on one ROS_DOMAIN_ID."""

    def __init__(self, domain: int | None = None, logdir: Path | None = None):
        self._own_domain = domain is None
        self.domain = domain if domain is not None else domain_id()
        self.logdir = logdir or Path(os.environ.get("STACK_LOG_DIR", "/tmp/stack-logs")) / f"d{self.domain}-{os.getpid()}-{time.time_ns()}"
        self.procs: list[Proc] = []

    def env(self, extra: dict[str, str] | None = None) -> dict[str, str]:
        e = dict(os.environ)
        e["ROS_DOMAIN_ID"] = str(self.domain)
        e.setdefault("ROS_DISTRO", "kilted")
        e.setdefault("RUST_LOG", "info,rustdds=error,ros2_client=error")
        if extra:
            e.update(extra)
        return e

    def start(self, name: str, exe: str, *args, env: dict[str, str] | None = None) -> Proc:
        p = Proc(name, [str(binary(exe)), *map(str, args)], self.env(env), self.logdir)
        self.procs.append(p)
        return p

    def sim(self, *args, name: str = "sim") -> Proc:
        return self.start(name, "sim_node", *args)

    def controller(self, law: str, *args, name: str | None = None) -> Proc:
        extra = ["--name", name] if name else []
        return self.start(name or law, "controller_node", "--law", law, *extra, *args)

    def close(self) -> None:
        for p in reversed(self.procs):
            p.stop(timeout=2.0)
        if self._own_domain:
            release_domain(self.domain)

    def logs(self) -> str:
        return "\n".join(f"===== {p.name} ({' '.join(p.args)})\n{p.output()}" for p in self.procs)


@dataclass
class Sample:
    """A received message with the local receive time (time.monotonic())."""

    t: float
    msg: object


@dataclass
class Recorder:
    samples: list[Sample] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def add(self, msg) -> None:
        with self.lock:
            self.samples.append(Sample(time.monotonic(), msg))

    def snapshot(self) -> list[Sample]:
        with self.lock:
            return list(self.samples)

    def msgs(self) -> list:
        return [s.msg for s in self.snapshot()]

    def clear(self) -> None:
        with self.lock:
            self.samples.clear()


def _qos(kind: str):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    if kind == "latched":
        return QoSProfile(
            depth=1,
            history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
    return QoSProfile(
        depth=100 if kind == "deep" else 10,
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


TOPIC_TYPES = {
    "/joint_states": ("sensor_msgs.msg", "JointState", "deep"),
    "/joint_command": ("sensor_msgs.msg", "JointState", "deep"),
    "/impulse": ("geometry_msgs.msg", "WrenchStamped", "normal"),
    "/active_controller": ("std_msgs.msg", "String", "latched"),
    "/diagnostics": ("diagnostic_msgs.msg", "DiagnosticArray", "normal"),
    "/clock": ("rosgraph_msgs.msg", "Clock", "normal"),
}


def msg_type(topic: str):
    import importlib

    mod, name, _ = TOPIC_TYPES[topic]
    return getattr(importlib.import_module(mod), name)


def _fastdds_verbosity(level: str | None) -> None:
    """Debugging aid: ``STACK_FASTDDS_LOG=warning`` (or ``info``) makes Fast DDS
    print its own warnings (discovery, matching, deserialisation) to stdout.
    rmw_fastrtps leaves Fast DDS at its default, errors only, and exposes no
    setting for it, so this calls ``eprosima::fastdds::dds::Log::SetVerbosity``
    in the libfastdds the process already loaded."""
    if not level:
        return
    import ctypes

    kinds = {"error": 0, "warning": 1, "info": 2}
    with open("/proc/self/maps") as maps:
        path = next(ln.split()[-1] for ln in maps if "/libfastdds.so" in ln)
    lib = ctypes.CDLL(path, mode=os.RTLD_NOLOAD | os.RTLD_NOW)
    lib._ZN8eprosima7fastdds3dds3Log12SetVerbosityENS2_4KindE(ctypes.c_int(kinds[level.lower()]))


class Ros:
    """An rclpy node on `domain`, spun in a background thread."""

    def __init__(self, domain: int, name: str = "harness", use_sim_time: bool = False):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter

        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        _fastdds_verbosity(os.environ.get("STACK_FASTDDS_LOG"))
        self.node = rclpy.create_node(
            name,
            context=self.ctx,
            parameter_overrides=[Parameter("use_sim_time", value=use_sim_time)],
        )
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.recorders: dict[str, Recorder] = {}
        self._pubs: dict[str, object] = {}
        self._param_clients: dict[str, object] = {}
        self._service_clients: dict[tuple[str, str], object] = {}
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop and self.ctx.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # noqa: BLE001 - shutting down races
                if self._stop:
                    return
                raise

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=2.0)
        try:
            self.executor.shutdown()
            self.node.destroy_node()
            self.rclpy.shutdown(context=self.ctx)
        except Exception:  # noqa: BLE001
            pass

    # -- topics ---------------------------------------------------------------
    def record(self, topic: str, qos: str | None = None) -> Recorder:
        if topic in self.recorders:
            return self.recorders[topic]
        rec = Recorder()
        kind = qos or TOPIC_TYPES[topic][2]
        self.node.create_subscription(msg_type(topic), topic, rec.add, _qos(kind))
        self.recorders[topic] = rec
        return rec

    def publisher(self, topic: str):
        if topic not in self._pubs:
            kind = TOPIC_TYPES[topic][2]
            self._pubs[topic] = self.node.create_publisher(msg_type(topic), topic, _qos(kind))
        return self._pubs[topic]

    def wait_subscribers(self, topic: str, n: int = 1, timeout: float = 10.0) -> bool:
        pub = self.publisher(topic)
        return wait_until(lambda: pub.get_subscription_count() >= n, timeout)

    def impulse(self, torque_xyz=(0.0, 1.0, 0.0), ack_timeout: float = 5.0) -> bool:
        """Publish one impulse and wait until every matched reader acknowledged
        it (a reader that matched us late gets it on the writer's resend).
        Returns False if not acknowledged within `ack_timeout`."""
        from geometry_msgs.msg import WrenchStamped
        from rclpy.duration import Duration

        m = WrenchStamped()
        m.header.frame_id = "world"
        m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z = map(float, torque_xyz)
        pub = self.publisher("/impulse")
        pub.publish(m)
        return pub.wait_for_all_acked(Duration(seconds=ack_timeout))

    # -- parameters -----------------------------------------------------------
    def _param_client(self, node: str):
        # One client per remote node: each new client is 12 more DDS endpoints
        # that every participant discovers and keeps (a leak in long runs).
        from rclpy.parameter_client import AsyncParameterClient

        if node not in self._param_clients:
            self._param_clients[node] = AsyncParameterClient(self.node, node)
        return self._param_clients[node]

    def _await(self, future, timeout: float):
        deadline = time.monotonic() + timeout
        while not future.done():
            if time.monotonic() > deadline:
                raise TimeoutError("service call timed out")
            time.sleep(0.01)
        return future.result()

    def set_param(self, node: str, name: str, value, timeout: float = 10.0):
        """Returns rcl_interfaces/SetParametersResult (successful, reason)."""
        from rclpy.parameter import Parameter

        client = self._param_client(node)
        if not client.wait_for_services(timeout_sec=timeout):
            raise TimeoutError(f"parameter services of {node} not available")
        res = self._await(client.set_parameters([Parameter(name, value=value)]), timeout)
        return res.results[0]

    def get_param(self, node: str, name: str, timeout: float = 10.0):
        from rclpy.parameter import parameter_value_to_python

        client = self._param_client(node)
        if not client.wait_for_services(timeout_sec=timeout):
            raise TimeoutError(f"parameter services of {node} not available")
        res = self._await(client.get_parameters([name]), timeout)
        return parameter_value_to_python(res.values[0])

    def list_params(self, node: str, timeout: float = 10.0) -> list[str]:
        client = self._param_client(node)
        if not client.wait_for_services(timeout_sec=timeout):
            raise TimeoutError(f"parameter services of {node} not available")
        res = self._await(client.list_parameters([], 0), timeout)
        return list(res.result.names)

    # -- services -------------------------------------------------------------
    def call(self, service: str, srv_type: str, timeout: float = 10.0, **fields):
        import importlib

        pkg, name = srv_type.split("/srv/") if "/srv/" in srv_type else srv_type.split("/")
        srv = getattr(importlib.import_module(f"{pkg}.srv"), name)
        # One client per service, kept (like the parameter clients): a new
        # client is new DDS endpoints, and its discovery would be timed with
        # every call.
        key = (service, srv_type)
        client = self._service_clients.get(key)
        if client is None:
            client = self._service_clients[key] = self.node.create_client(srv, service)
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f"service {service} not available")
        req = srv.Request()
        for k, v in fields.items():
            setattr(req, k, v)
        return self._await(client.call_async(req), timeout)

    # -- graph ----------------------------------------------------------------
    def node_names(self) -> list[str]:
        return sorted(self.node.get_node_names())

    def topics(self) -> dict[str, list[str]]:
        return {n: t for n, t in self.node.get_topic_names_and_types()}


def wait_until(pred: Callable[[], bool], timeout: float, interval: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(interval)
    return bool(pred())


def stamp_s(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def diag_values(arr, suffix: str) -> dict[str, str]:
    """Key/values of the DiagnosticStatus whose name ends with `suffix`."""
    for st in arr.status:
        if st.name.endswith(suffix):
            return {kv.key: kv.value for kv in st.values}
    return {}


def diag_status(arr, suffix: str):
    for st in arr.status:
        if st.name.endswith(suffix):
            return st
    return None


def level(status) -> int:
    """DiagnosticStatus.level as an int (rclpy maps the ROS `byte` to bytes)."""
    lv = status.level
    return lv[0] if isinstance(lv, (bytes, bytearray)) else int(lv)
