"""An rclpy node in a private ``Context`` on a test's domain, spun on a
background thread: it records topics, publishes impulses and commands, and
calls the parameter and std_srvs services -- the same calls ``ros2 param set`` /
``ros2 service call`` / ``ros2 topic echo`` make. Tests that need their own
nodes (other names, ``use_sim_time``, their own publishers and clients) add
them to the same context and executor with :meth:`Ros.add_node`."""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, field

from .waits import wait_until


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


def topic_info(topic: str, like: str | None = None):
    """(module, type, QoS kind) of one of the stack's topics: by its name, by the name of the
    stack topic it stands for (`like`, for a remapped one), or by its last token (a namespaced
    ``/robot1/joint_states`` is a ``/joint_states``)."""
    if like is not None:
        return TOPIC_TYPES[like]
    if topic in TOPIC_TYPES:
        return TOPIC_TYPES[topic]
    return TOPIC_TYPES["/" + topic.rsplit("/", 1)[-1]]


def msg_type(topic: str, like: str | None = None):
    import importlib

    mod, name, _ = topic_info(topic, like)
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
        self._extra_nodes: list = []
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
            for n in self._extra_nodes:
                n.destroy_node()
            self.node.destroy_node()
            self.rclpy.shutdown(context=self.ctx)
        except Exception:  # noqa: BLE001
            pass

    # -- more nodes, and waiting while they spin ------------------------------
    def add_node(self, name: str, **kwargs):
        """Another rclpy node in this context, spun by the same background
        thread (keywords go to ``rclpy.node.Node``: ``parameter_overrides``,
        ...); destroyed by :meth:`close`. Its callbacks run on that thread."""
        from rclpy.node import Node

        node = Node(name, context=self.ctx, **kwargs)
        self._extra_nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(self, pred, timeout: float) -> bool:
        """Wait (the nodes keep spinning) until `pred` is true or `timeout` s passed."""
        return wait_until(pred, timeout)

    def spin_for(self, seconds: float) -> None:
        """Let the nodes spin for `seconds`."""
        time.sleep(seconds)

    # -- topics ---------------------------------------------------------------
    def record(self, topic: str, qos: str | None = None, like: str | None = None) -> Recorder:
        """Record `topic` (a stack topic, namespaced or not; `like` names the stack topic a
        remapped one stands for)."""
        if topic in self.recorders:
            return self.recorders[topic]
        rec = Recorder()
        kind = qos or topic_info(topic, like)[2]
        self.node.create_subscription(msg_type(topic, like), topic, rec.add, _qos(kind))
        self.recorders[topic] = rec
        return rec

    def publisher(self, topic: str):
        if topic not in self._pubs:
            kind = topic_info(topic)[2]
            self._pubs[topic] = self.node.create_publisher(msg_type(topic), topic, _qos(kind))
        return self._pubs[topic]

    def wait_subscribers(self, topic: str, n: int = 1, timeout: float = 10.0) -> bool:
        pub = self.publisher(topic)
        return wait_until(lambda: pub.get_subscription_count() >= n, timeout)

    def impulse(
        self, torque_xyz=(0.0, 1.0, 0.0), ack_timeout: float = 5.0, frame_id: str = "world", topic: str = "/impulse"
    ) -> bool:
        """Publish one impulse on the link `frame_id` ("world": the sim's
        default, the top link) and wait until every matched reader
        acknowledged it (a reader that matched us late gets it on the
        writer's resend). Returns False if not acknowledged within
        `ack_timeout`."""
        from geometry_msgs.msg import WrenchStamped
        from rclpy.duration import Duration

        m = WrenchStamped()
        m.header.frame_id = frame_id
        m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z = map(float, torque_xyz)
        pub = self.publisher(topic)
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
        # Woken by the future's done callback (run by the spin thread), so a
        # reply is seen as soon as it arrives; the poll is only a safety net.
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        deadline = time.monotonic() + timeout
        while not future.done():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError("service call timed out")
            done.wait(min(remaining, 0.01))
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
