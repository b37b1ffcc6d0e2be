"""A small stand-in for the `ros2` CLI, on rclpy, for machines without a ROS 2
install (`launch_scripts/ros2 ...` runs it). Same words as the real CLI:

    ros2 node list
    ros2 topic list -t
    ros2 topic echo /joint_states [--once] [--count N]
    ros2 param list /sim
    ros2 param get /sim active_controller
    ros2 param set /sim active_controller gains
    ros2 service call /sim/pause std_srvs/srv/SetBool "{data: true}"
    ros2 impulse 1.0            # (ours) a WrenchStamped torque about +y on /impulse

With a real ROS 2 install, use the real `ros2` CLI: the topics, types,
parameters and services are the same.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from . import TOPIC_TYPES, Ros, wait_until


def _value(text: str):
    """Parse a parameter value the way `ros2 param set` does (YAML)."""
    import yaml

    return yaml.safe_load(text)


def _fmt(msg, indent: int = 0) -> str:
    """YAML-ish rendering like `ros2 topic echo`."""
    pad = "  " * indent
    out = []
    for f in msg.get_fields_and_field_types():
        v = getattr(msg, f)
        if hasattr(v, "get_fields_and_field_types"):
            out.append(f"{pad}{f}:")
            out.append(_fmt(v, indent + 1))
        elif isinstance(v, (list, tuple)) or type(v).__name__ == "array":
            items = list(v)
            if items and hasattr(items[0], "get_fields_and_field_types"):
                out.append(f"{pad}{f}:")
                for it in items:
                    body = _fmt(it, indent + 2).lstrip()
                    out.append(f"{pad}- {body}")
            else:
                out.append(f"{pad}{f}:")
                out.extend(f"{pad}- {x!r}" if isinstance(x, str) else f"{pad}- {x}" for x in items)
        else:
            out.append(f"{pad}{f}: {v!r}" if isinstance(v, str) else f"{pad}{f}: {v}")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="ros2", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    n = sub.add_parser("node").add_subparsers(dest="sub", required=True)
    n.add_parser("list")
    t = sub.add_parser("topic").add_subparsers(dest="sub", required=True)
    tl = t.add_parser("list")
    tl.add_argument("-t", "--show-types", action="store_true")
    te = t.add_parser("echo")
    te.add_argument("topic")
    te.add_argument("--once", action="store_true")
    te.add_argument("--count", type=int, default=0)
    te.add_argument("--timeout", type=float, default=0.0)
    p = sub.add_parser("param").add_subparsers(dest="sub", required=True)
    pl = p.add_parser("list")
    pl.add_argument("node")
    pg = p.add_parser("get")
    pg.add_argument("node")
    pg.add_argument("name")
    ps = p.add_parser("set")
    ps.add_argument("node")
    ps.add_argument("name")
    ps.add_argument("value")
    s = sub.add_parser("service").add_subparsers(dest="sub", required=True)
    sc = s.add_parser("call")
    sc.add_argument("service")
    sc.add_argument("type")
    sc.add_argument("values", nargs="?", default="{}")
    im = sub.add_parser("impulse")
    im.add_argument("torque", type=float, help="N·m about the joint axis (+y), for one tick")
    im.add_argument("--link", default="world",
                    help="the body pushed (header.frame_id): sphere, leg, lower, upper; world = the top one")
    args = ap.parse_args(argv)

    domain = int(os.environ.get("ROS_DOMAIN_ID", "0"))
    ros = Ros(domain, name=f"ros2cli_{os.getpid()}")
    try:
        if args.cmd == "node":
            time.sleep(1.0)  # discovery
            for name in ros.node_names():
                print(f"/{name}" if not name.startswith("/") else name)
        elif args.cmd == "topic" and args.sub == "list":
            time.sleep(1.0)
            for name, types in sorted(ros.topics().items()):
                print(f"{name} [{', '.join(types)}]" if args.show_types else name)
        elif args.cmd == "topic":
            if args.topic not in TOPIC_TYPES:
                print(f"unknown topic {args.topic}; known: {', '.join(TOPIC_TYPES)}", file=sys.stderr)
                return 2
            rec = ros.record(args.topic)
            want = 1 if args.once else args.count
            seen = 0
            start = time.monotonic()
            while True:
                msgs = rec.msgs()
                for m in msgs[seen:]:
                    print(_fmt(m))
                    print("---", flush=True)
                    seen += 1
                    if want and seen >= want:
                        return 0
                if args.timeout and time.monotonic() - start > args.timeout:
                    return 0 if seen else 1
                time.sleep(0.02)
        elif args.cmd == "param" and args.sub == "list":
            for name in sorted(ros.list_params(args.node)):
                print(f"  {name}")
        elif args.cmd == "param" and args.sub == "get":
            v = ros.get_param(args.node, args.name)
            print(f"Parameter value is: {v}")
        elif args.cmd == "param" and args.sub == "set":
            r = ros.set_param(args.node, args.name, _value(args.value))
            if r.successful:
                print("Set parameter successful")
                return 0
            print(f"Setting parameter failed: {r.reason}")
            return 1
        elif args.cmd == "service":
            fields = _value(args.values) or {}
            res = ros.call(args.service, args.type, **fields)
            print(f"response:\n{res}")
        elif args.cmd == "impulse":
            if not ros.wait_subscribers("/impulse", 1, timeout=10.0):
                print("no subscriber on /impulse (is sim_node running on this ROS_DOMAIN_ID?)", file=sys.stderr)
                return 1
            time.sleep(0.5)  # let the sim's reader match us too, not only we it
            if not ros.impulse((0.0, args.torque, 0.0), frame_id=args.link):
                print("impulse published but not acknowledged by every subscriber within 5 s", file=sys.stderr)
                return 1
            print(f"impulse {args.torque} N·m about +y on '{args.link}' published and acknowledged")
        return 0
    except (TimeoutError, KeyboardInterrupt) as e:
        print(f"ros2: {e}", file=sys.stderr)
        return 1
    finally:
        ros.close()


if __name__ == "__main__":
    sys.exit(main())
