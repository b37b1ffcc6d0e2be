"""`plot` of a bag that holds several robots: two robots in `/robot1` and `/robot2` on one domain
(each a sim, an active `lqr` and a standby `gains`, started with `--ros-args -r __ns:=...` as
`launch.sh --robots` starts them), both recorded by one `record` into one bag, an impulse on
`/robot2` only. `plot --namespace` of each robot shows that robot's motion and nothing of the
other's; without the flag the bag is refused with the namespaces it holds."""

from __future__ import annotations

import re
import time

from harness import wait_until

ROBOTS = ("/robot1", "/robot2")
# Each robot's topics as `record` subscribes them (absolute, so no namespace of its own), and
# the global /diagnostics and robot 1's remapped clock, which belong to no robot.
TOPICS = [f"{ns}/{t}" for ns in ROBOTS for t in ("joint_states", "joint_command", "impulse", "active_controller")]
EXTRA = ["/diagnostics", "/robot1/clock"]


def start_robot(stack, ns: str) -> None:
    tag = ns.strip("/")
    ros = ["--ros-args", "-r", f"__ns:={ns}"]
    stack.start(f"{tag}-lqr", "controller_node", "--law", "lqr", *ros)
    stack.start(f"{tag}-gains", "controller_node", "--law", "gains", *ros)
    stack.start(f"{tag}-sim", "sim_node", "--active", "lqr", *ros, "-r", f"/clock:={ns}/clock")


def subscribed(log: str) -> set[str]:
    """The topics `record` says it subscribed (its log may carry ANSI colours)."""
    plain = re.sub(r"\x1b\[[0-9;]*m", "", log)
    return set(re.findall(r"subscribed topic=(\S+)", plain))


def recorded_counts(out: str) -> dict[str, int]:
    line = next(l for l in out.splitlines() if l.startswith("RECORDED"))
    return {k: int(v) for k, v in (kv.split("=") for kv in line.split("(", 1)[1].rstrip(")").split(", "))}


def peak(out: str) -> float:
    m = re.search(r"peak \|θ\|:\s+([0-9.]+) rad", out)
    assert m, out
    return float(m.group(1))


def test_plot_picks_one_robot_out_of_a_two_robot_bag(stack, ros_factory, tmp_path):
    for ns in ROBOTS:
        start_robot(stack, ns)
    time.sleep(1.0)  # the rclpy node joins after the robots (see test_namespaces.py)
    ros = ros_factory()
    bag = tmp_path / "robots"
    rec = stack.start("record", "record", "-o", bag, *TOPICS, *EXTRA)
    # Topics given by absolute name are subscribed once discovered: wait for all of them.
    assert wait_until(lambda: set(TOPICS) <= subscribed(rec.output()), 20.0), rec.output()
    states = {ns: ros.record(f"{ns}/joint_states") for ns in ROBOTS}
    assert wait_until(lambda: all(len(s.msgs()) > 10 for s in states.values()), 20.0)
    # The push's writer is made and matched by robot 2's sim and by `record` before it is used:
    # a reader that has not yet discovered a new writer drops its first sample and gets it on the
    # writer's next heartbeat (3 s in Fast DDS), which `record` would stamp seconds after the sim
    # applied it. The second's wait lets each reader's side of the match settle too.
    assert ros.wait_subscribers("/robot2/impulse", 2, timeout=20.0)
    time.sleep(1.0)
    # A push on robot 2 only, sent again until robot 2 moves after it and every reader acked it.
    for _ in range(4):
        before = len(states["/robot2"].msgs())
        acked = ros.impulse((0.0, 3.0, 0.0), topic="/robot2/impulse", ack_timeout=3.0)
        moved = wait_until(lambda: max((abs(m.position[0]) for m in states["/robot2"].msgs()[before:]),
                                       default=0.0) > 1e-3, 2.0)
        if acked and moved:
            break
    time.sleep(1.5)
    assert rec.stop() == 0, rec.output()
    counts = recorded_counts(rec.output())
    assert counts["/robot1/joint_states"] > 30 and counts["/robot2/joint_states"] > 30, counts
    assert counts.get("/robot2/impulse", 0) >= 1, counts

    # Without a namespace: refused, naming both robots, no figure.
    r = stack.run("plot-any", "plot", bag, "--out", tmp_path / "any.png", timeout=60).completed()
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "/robot1, /robot2" in r.stderr and "--namespace" in r.stderr, r.stderr
    assert not (tmp_path / "any.png").exists()

    # Robot 2 (with the slash): its own states, its push from its /impulse, its motion.
    png2 = tmp_path / "robot2.png"
    r2 = stack.run("plot-robot2", "plot", bag, "--namespace", "/robot2", "--out", png2, timeout=60).completed()
    assert r2.returncode == 0, r2.stderr
    assert png2.stat().st_size > 10_000
    head = r2.stdout.splitlines()[0]
    assert "robot /robot2" in head, r2.stdout
    m = re.search(r"impulse:\s+\+([0-9.]+) N·m for one tick", r2.stdout)
    assert m and abs(float(m.group(1)) - 3.0) < 1e-9, r2.stdout
    assert "inferred" not in r2.stdout, r2.stdout
    assert peak(r2.stdout) > 1e-3, r2.stdout

    # Robot 1 (without the slash): at rest all along, no push, lqr in charge.
    r1 = stack.run("plot-robot1", "plot", bag, "--namespace", "robot1", "--out", tmp_path / "robot1.png",
                   timeout=60).completed()
    assert r1.returncode == 0, r1.stderr
    assert "robot /robot1" in r1.stdout.splitlines()[0], r1.stdout
    assert "impulse:      none" in r1.stdout, r1.stdout
    assert peak(r1.stdout) == 0.0, r1.stdout

    # Each plot has exactly its robot's states (no sample of the other robot's).
    for ns, out in (("/robot1", r1.stdout), ("/robot2", r2.stdout)):
        n = int(re.search(r"(\d+) samples", out.splitlines()[0]).group(1))
        # Duplicate stamps would be folded; the sims publish each stamp once in real time.
        assert n == counts[f"{ns}/joint_states"], (ns, n, counts)

    # A robot the bag does not hold: refused, naming those it does.
    r = stack.run("plot-robot3", "plot", bag, "--namespace", "/robot3", timeout=60).completed()
    assert r.returncode == 2 and "/robot1, /robot2" in r.stderr, r.stderr
