"""Reading the stack's messages: stamps and diagnostics."""

from __future__ import annotations


def stamp_s(msg) -> float:
    """header.stamp in seconds."""
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def diag_values(arr, suffix: str) -> dict[str, str]:
    """Key/values of the DiagnosticStatus whose name ends with `suffix`."""
    for st in arr.status:
        if st.name.endswith(suffix):
            return {kv.key: kv.value for kv in st.values}
    return {}


def diag_status(arr, suffix: str):
    """The DiagnosticStatus whose name ends with `suffix`, or None."""
    for st in arr.status:
        if st.name.endswith(suffix):
            return st
    return None


def level(status) -> int:
    """DiagnosticStatus.level as an int (rclpy maps the ROS `byte` to bytes)."""
    lv = status.level
    return lv[0] if isinstance(lv, (bytes, bytearray)) else int(lv)


def controller_of(frame_id_or_cmd) -> str:
    """The sending controller of a `/joint_command` (its frame_id is `<name>`
    or `<name>@<sim instance>`); takes the message or its frame_id."""
    f = frame_id_or_cmd if isinstance(frame_id_or_cmd, str) else frame_id_or_cmd.header.frame_id
    return f.split("@")[0]
