"""Malformed input for the stack's subscribed topics and its DDS ports.

Every generator yields ``(reason, message)`` where `reason` is the
``rejected_command_<reason>`` / ``rejected_impulse_<reason>`` counter of
``sim: commands`` / ``sim: impulses`` the sim must bump for it (see
sim_node/src/wire.rs and supervisor.rs for the order of the checks). Each
message carries exactly one defect, so the per-reason counters can be checked.
`message` is an rclpy message object or, for ``undecodable``, raw CDR bytes
(``Publisher.publish(bytes)`` sends serialized data unchanged).

Stamps are never on the sim's tick grid (1.000000001 s by default), so even a
message the sim would otherwise accept could never answer a real state.

Messages are built from a seeded ``random.Random``: a failure is reproducible
from the seed the test prints.
"""

from __future__ import annotations

import math
import random
import socket
import struct
from typing import Iterator

from .domains import dds_ports  # noqa: F401  (the ports to spray: re-exported for the fuzz tests)

NAN = float("nan")
INF = float("inf")
MAX_TORQUE = 1000.0  # sim_node's default --max-torque-nm / --max-velocity-rad-s
MAX_SOURCE_LEN = 128
COMMAND_REASONS = ("bad_length", "non_finite", "out_of_range", "wrong_joint", "no_source", "wrong_stamp", "undecodable")
IMPULSE_REASONS = ("non_finite", "out_of_range", "wrong_stamp")


def _huge(rng: random.Random) -> float:
    return rng.choice([1.0, -1.0]) * rng.choice([1e3 + 1.0, 5e3, 1e6, 1e12, 1e100, 1.7e308])


def _nonfinite(rng: random.Random) -> float:
    return rng.choice([NAN, INF, -INF, -NAN])


def _bad_stamp(rng: random.Random) -> tuple[int, int]:
    """(sec, nanosec) far in the past or future of any sim/wall time, never on
    the sim's tick grid; or an invalid nanosec."""
    return rng.choice(
        [
            (-(2**31), rng.randrange(10**9)),
            (-rng.randrange(1, 10**6), rng.randrange(10**9)),
            (rng.randrange(10**5, 10**9), rng.randrange(1, 10**9, 7)),
            (2**31 - 1, 999_999_999),
            (rng.randrange(0, 100), 10**9 + rng.randrange(2**32 - 10**9)),  # nanosec >= 1e9: invalid
        ]
    )


def _garbage_text(rng: random.Random, n: int) -> str:
    alphabet = "abcXYZ019_-/.:~ \t\n\x07\x1b\u00e9\u4e2d\U0001f600\ufffd"
    return "".join(rng.choice(alphabet) for _ in range(n))


def _command(joint: str, frame: str, sec: int = 1, nanosec: int = 1, *, effort=(0.5,), velocity=(), position=(), name=None):
    from sensor_msgs.msg import JointState

    m = JointState()
    m.header.frame_id = frame
    m.header.stamp.sec = sec
    m.header.stamp.nanosec = nanosec
    m.name = list(name) if name is not None else [joint]
    m.position = [float(x) for x in position]
    m.velocity = [float(x) for x in velocity]
    m.effort = [float(x) for x in effort]
    return m


def malformed_commands(rng: random.Random, n: int, joint: str, active: str) -> Iterator[tuple[str, object]]:
    """`n` malformed /joint_command messages. Those that carry the *active*
    controller's name have a stamp no tick will ever have (wrong_stamp); the
    others use per-message garbage that fails validation before the source
    registry is touched, so the fuzz never fills the registry of sources."""
    from rclpy.serialization import serialize_message

    other_joints = ["hip", "", "Ankle", "ankle ", " ankle", "knee", _garbage_text(rng, 5)]
    for i in range(n):
        kind = COMMAND_REASONS[i % len(COMMAND_REASONS)]
        frame = active  # wrong_* on the active name would be the worst case
        if kind == "bad_length":
            variant = rng.randrange(6)
            if variant == 0:
                m = _command(joint, frame, name=[])
            elif variant == 1:
                m = _command(joint, frame, name=[joint, joint])
            elif variant == 2:
                m = _command(joint, frame, effort=())
            elif variant == 3:
                m = _command(joint, frame, effort=[0.1] * rng.randrange(2, 64))
            elif variant == 4:
                m = _command(joint, frame, position=[0.0])
            else:
                m = _command(joint, frame, velocity=[0.1, 0.2], effort=[1.0])
        elif kind == "non_finite":
            if rng.random() < 0.5:
                m = _command(joint, frame, effort=[_nonfinite(rng)])
            else:
                m = _command(joint, frame, velocity=[_nonfinite(rng)], effort=[1.0])
        elif kind == "out_of_range":
            v = rng.randrange(3)
            if v == 0:
                m = _command(joint, frame, effort=[_huge(rng)])
            elif v == 1:
                m = _command(joint, frame, velocity=[_huge(rng)], effort=[1.0])
            else:
                m = _command(joint, frame, velocity=[0.1], effort=[-rng.uniform(1e-9, 10.0)])
        elif kind == "wrong_joint":
            m = _command(joint, frame, name=[rng.choice(other_joints)])
            if m.name[0] == joint:
                m.name = ["hip"]
        elif kind == "no_source":
            v = rng.randrange(3)
            if v == 0:
                frame = ""
            elif v == 1:
                frame = _garbage_text(rng, rng.randrange(1, 20)) + "\x07"
            else:
                frame = "x" * rng.randrange(MAX_SOURCE_LEN + 1, 4096)
            m = _command(joint, frame, effort=[rng.uniform(-5, 5)])
        elif kind == "wrong_stamp":
            sec, ns = _bad_stamp(rng)
            m = _command(joint, frame, sec=sec, nanosec=ns, effort=[rng.uniform(-5, 5)])
        else:  # undecodable: broken CDR through a real DDS writer
            yield kind, _broken_cdr(rng, joint, frame)
            continue
        yield kind, m


def _broken_cdr(rng: random.Random, joint: str, frame: str) -> bytes:
    """Bytes that do not decode as a JointState: truncated, lying length
    prefixes, random bodies. rclpy's serializer pads its buffer with junk past
    the end of the message, so a candidate is checked with rclpy's own
    deserializer and redrawn if it still decodes."""
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState

    good = bytes(serialize_message(_command(joint, frame, effort=[rng.uniform(-5, 5)])))
    for _ in range(50):
        b = bytearray(good)
        v = rng.randrange(4)
        if v == 0:
            data = bytes(b[: rng.randrange(4, len(b) - 1)])  # truncated
        elif v == 1:
            name_count = 16 + (len(frame.encode()) + 1 + 3) // 4 * 4
            off = rng.choice([12, name_count])  # frame_id length or name[] count lies
            b[off:off + 4] = struct.pack("<I", rng.choice([0x7FFFFFFF, 0xFFFFFFFF, 10**9]))
            data = bytes(b)
        elif v == 2:
            data = b"\x00\x01\x00\x00" + bytes(rng.randrange(256) for _ in range(rng.randrange(0, 64)))
        else:
            data = bytes(b[:4]) + b"\xff" * rng.randrange(1, 12)
        try:
            deserialize_message(data, JointState)
        except Exception:  # noqa: BLE001 - what we want
            return data
    return bytes(good[:4]) + b"\xff" * 8


def malformed_impulses(rng: random.Random, n: int) -> Iterator[tuple[str, object]]:
    """`n` malformed /impulse messages: none of them may move the body."""
    from geometry_msgs.msg import WrenchStamped

    for i in range(n):
        kind = IMPULSE_REASONS[i % len(IMPULSE_REASONS)]
        m = WrenchStamped()
        m.header.frame_id = rng.choice(["world", "", _garbage_text(rng, 8), "x" * 300])
        t, f = m.wrench.torque, m.wrench.force
        if kind == "non_finite":
            field = rng.choice([t, f])
            setattr(field, rng.choice("xyz"), _nonfinite(rng))
        elif kind == "out_of_range":
            if rng.random() < 0.5:
                setattr(t, rng.choice("xyz"), _huge(rng))
            else:  # any force is out of range (no point of application)
                setattr(f, rng.choice("xyz"), rng.choice([1e-12, 1.0, -3.0, 1e9]))
                setattr(t, rng.choice("xyz"), 1.0)
        else:
            sec, ns = _bad_stamp(rng)
            m.header.stamp.sec, m.header.stamp.nanosec = sec, ns
            setattr(t, rng.choice("xyz"), rng.uniform(-2, 2) or 1.0)
        yield kind, m


def malformed_states(rng: random.Random, n: int, joint: str) -> Iterator[object]:
    """Fake /joint_states a controller must not answer with a non-finite
    command: non-finite values, wrong lengths, absurd magnitudes. Stamps are
    far from any sim tick so no answer can ever be applied."""
    from sensor_msgs.msg import JointState

    for _ in range(n):
        m = JointState()
        sec, ns = _bad_stamp(rng)
        m.header.stamp.sec, m.header.stamp.nanosec = sec, min(ns, 999_999_999)
        m.header.frame_id = rng.choice(["", _garbage_text(rng, 6)])
        m.name = [joint]
        m.position, m.velocity, m.effort = [0.0], [0.0], [0.0]
        v = rng.randrange(4)
        if v == 0:
            m.position = [_nonfinite(rng)]
        elif v == 1:
            m.velocity = [_nonfinite(rng)]
        elif v == 2:
            m.position = [rng.choice([1e300, -1e300, 1.7e308, -1.7e308, 1e20])]
            m.velocity = [rng.choice([1e300, -1e300, 1.7e308, 0.0])]
        else:
            m.position = [0.1] * rng.randrange(0, 5)
            m.velocity = [0.1] * rng.randrange(2, 5)
            m.name = [joint] * rng.randrange(0, 3)
        yield m


# -- raw UDP (at the ports of domains.dds_ports) -----------------------------------


def garbage_datagram(rng: random.Random) -> bytes:
    """Random bytes, or an RTPS header followed by random / lying submessages."""
    kind = rng.randrange(4)
    if kind == 0:
        return bytes(rng.randrange(256) for _ in range(rng.randrange(0, 1400)))
    header = b"RTPS" + bytes([2, rng.choice([1, 2, 3, 4, 9])]) + bytes([0x01, 0x0F]) + rng.randbytes(12)
    body = bytearray()
    for _ in range(rng.randrange(1, 6)):
        sub_id = rng.choice([0x01, 0x06, 0x07, 0x08, 0x09, 0x0C, 0x0E, 0x12, 0x13, 0x15, 0x16, rng.randrange(256)])
        flags = rng.randrange(256)
        payload = rng.randbytes(rng.randrange(0, 200))
        length = len(payload) if kind != 2 else rng.choice([0, 0xFFFF, len(payload) + 100, 3])
        endian = "<" if flags & 1 else ">"
        body += struct.pack(endian + "BBH", sub_id, flags, 0)[:2] + struct.pack(endian + "H", length) + payload
    if kind == 3:
        body = body[: rng.randrange(0, len(body) + 1)]
    return header + bytes(body)


def spray_udp(rng: random.Random, ports: list[int], count: int, host: str = "127.0.0.1") -> int:
    """Send `count` garbage datagrams round-robin over `ports`. Returns how many were sent."""
    sent = 0
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for i in range(count):
            try:
                s.sendto(garbage_datagram(rng), (host, ports[i % len(ports)]))
                sent += 1
            except OSError:
                pass
    return sent


def gain_from_log(log: str) -> tuple[float, float] | None:
    """K of a torque-feedback controller from its start-up line
    (`("k", "[18.692054640, 5.960980610]")`), to 9 decimals: enough to tell
    which law set a torque (compare with a 1e-6 relative tolerance) without a
    parameter-service round trip."""
    import re

    m = re.search(r'\("k", "\[([-0-9.e+]+), ([-0-9.e+]+)\]"\)', log)
    return (float(m.group(1)), float(m.group(2))) if m else None


def law_matches(k: tuple[float, float], theta: float, omega: float, effort: float, rel: float = 1e-6) -> bool:
    u = -(k[0] * theta + k[1] * omega)
    return abs(effort - u) <= rel * max(abs(u), abs(effort)) + 1e-300


def vm_rss_kb(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


def finite(xs) -> bool:
    """Every value finite (floats, or their repr strings as the netns agent sends them)."""
    return all(math.isfinite(float(x)) for x in xs)
