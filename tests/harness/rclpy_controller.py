"""The baseline a ROS 2 user would write: the ``gains`` law as a small rclpy node.

Same contract as ``controller_node --law gains``: answer every ``/joint_states``
sample with one ``/joint_command`` (``sensor_msgs/JointState``) carrying
``header.stamp`` = the state's stamp, ``header.frame_id`` = this controller's
name, ``name`` = the state's joint and ``effort = [-(K0*theta + K1*omega)]``
(target 0, K default the paper's [320, 25]). QoS on both topics is the stack's:
reliable, volatile, keep last 10. One ``SingleThreadedExecutor``, no extra
threads, nothing clever: this is what the benchmark compares the Rust node with.

Run: ``ROS_DOMAIN_ID=7 .venv/bin/python tests/harness/rclpy_controller.py --name rclpy``.
It prints ``ready`` on stdout once its endpoints exist, and a summary line
(states, commands) when stopped with SIGINT/SIGTERM.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--name", default="rclpy", help="node name and header.frame_id of the commands")
    ap.add_argument("--k", type=float, nargs=2, default=[320.0, 25.0], metavar=("K0", "K1"))
    ap.add_argument("--domain", type=int, default=None, help="ROS domain id (default: ROS_DOMAIN_ID)")
    args = ap.parse_args(argv)

    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    init_kw = {} if args.domain is None else {"domain_id": args.domain}
    rclpy.init(**init_kw)
    node = rclpy.create_node(args.name)
    qos = QoSProfile(
        depth=10,
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )
    pub = node.create_publisher(JointState, "/joint_command", qos)
    k0, k1 = args.k
    name = args.name
    counts = {"states": 0, "commands": 0, "rejected": 0}

    def on_state(msg: JointState) -> None:
        counts["states"] += 1
        if len(msg.name) != 1 or len(msg.position) != 1 or len(msg.velocity) != 1:
            counts["rejected"] += 1
            return
        x, v = msg.position[0], msg.velocity[0]
        if not (math.isfinite(x) and math.isfinite(v)):
            counts["rejected"] += 1
            return
        cmd = JointState()
        cmd.header.stamp = msg.header.stamp
        cmd.header.frame_id = name
        cmd.name = [msg.name[0]]
        cmd.effort = [-(k0 * x + k1 * v)]
        pub.publish(cmd)
        counts["commands"] += 1

    node.create_subscription(JointState, "/joint_states", on_state, qos)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    # rclpy turns SIGINT into a context shutdown; treat SIGTERM the same way.
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    print("ready", flush=True)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        print(
            f"rclpy controller '{name}' stopped: {counts['states']} states, "
            f"{counts['commands']} commands, {counts['rejected']} states rejected",
            flush=True,
        )
        try:
            executor.shutdown()
            node.destroy_node()
        except Exception:  # noqa: BLE001 - shutting down races
            pass
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
