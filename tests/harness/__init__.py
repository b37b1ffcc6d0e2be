"""The one harness of the stack's cross-process tests and tools.

* :mod:`.domains` -- :func:`domain_id` / :func:`free_domain` give every test
  its own ``ROS_DOMAIN_ID`` (locked against other users on this host);
  :func:`release_domain` gives it back; :func:`dds_ports` are its RTPS ports.
* :mod:`.procs` -- :func:`bin_dir` / :func:`binary` find the workspace
  binaries (``STACK_BIN_DIR``; a missing one skips the test, or fails it with
  ``STACK_REQUIRE_BINS``), :func:`log_dir` is where logs go
  (``STACK_LOG_DIR``), :class:`Proc` is the child-process wrapper (own
  session, output to files, process group killed on close;
  :meth:`Proc.completed` reports a finished one as ``subprocess.run`` does).
* :mod:`.stack` -- :class:`Stack` starts ``sim_node`` / ``controller_node`` /
  ``record`` / any binary as children on one domain (``Stack.run`` runs one
  to completion) and kills them all on ``close()`` (pytest fixtures call it
  on teardown, also after a failure).
* :mod:`.ros` -- :class:`Ros` is a real rclpy node in a private ``Context`` on
  that domain, spun on a background thread: it records topics, publishes
  impulses and commands, and calls the parameter and std_srvs services -- the
  same calls ``ros2 param set`` / ``ros2 service call`` / ``ros2 topic echo``
  make.
* :mod:`.waits`, :mod:`.messages` -- :func:`wait_until`,
  :func:`wait_in_charge` (the watchdog shows a controller in charge),
  :func:`alarm_deadline` (a per-test deadline without pytest-timeout),
  :func:`stamp_s` and the diagnostics readers.
* :mod:`.netns` (hosts in network namespaces; :func:`.netns.stack_on_lab`
  for a fixture), :mod:`.fuzzwire` (malformed
  input), :mod:`.ros2cli` and :mod:`.rclpy_controller` (tools) build on these.
"""

from __future__ import annotations

from .domains import dds_ports, domain_id, free_domain, release_domain
from .messages import controller_of, diag_status, diag_values, level, stamp_s
from .procs import REPO, Proc, bin_dir, binary, log_dir, missing_binary
from .ros import TOPIC_TYPES, Recorder, Ros, Sample, msg_type
from .stack import Stack
from .waits import alarm_deadline, wait_in_charge, wait_until

__all__ = [
    "controller_of",
    "REPO",
    "TOPIC_TYPES",
    "Proc",
    "Recorder",
    "Ros",
    "Sample",
    "Stack",
    "bin_dir",
    "binary",
    "dds_ports",
    "diag_status",
    "diag_values",
    "domain_id",
    "free_domain",
    "level",
    "log_dir",
    "missing_binary",
    "msg_type",
    "release_domain",
    "stamp_s",
    "alarm_deadline",
    "wait_in_charge",
    "wait_until",
]
