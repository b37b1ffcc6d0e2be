"""The parameter contract of both nodes, as rclpy sees it: every parameter is
described (type, description with its unit, read_only for the start-up ones,
ranges), `get_parameter_types` agrees, a `ros2 param dump` of a running node
is a params file the same binary accepts, refusals stay bounded, and the
watchdog reports the fallback that is set now, not the one at start-up."""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import pytest

from harness import binary, diag_status, diag_values, level, wait_until

# The run-time parameters of the README's contract tables; all others are read-only.
SIM_RUNTIME = {"active_controller", "fallback", "fallback_damping", "failover", "command_timeout_ticks"}
CTL_RUNTIME = {"k", "q", "r", "s", "servo_max_torque_nm", "target_rad", "torque_limit_nm",
               "design_model", "design_substeps", "mass_kg", "length_m", "gravity", "b"}
# A unit each of these descriptions must name.
SIM_UNITS = {"rate_hz": "Hz", "command_timeout_ticks": "ticks", "max_torque_nm": "N·m",
             "fallback_damping": "N·m·s/rad", "command_deadline_ms": "ms", "mass_kg": "kg"}
CTL_UNITS = {"period_s": "s", "target_rad": "rad", "torque_limit_nm": "N·m", "design_substeps": "steps"}
BUILTIN = {"use_sim_time"}
BATCH = 3  # small describe replies: independent of the large-reply transport fix


def client(ros, node: str):
    c = ros._param_client(node)
    assert c.wait_for_services(timeout_sec=15.0), f"parameter services of {node} not available"
    return c


def describe(ros, node: str, names: list[str]):
    c = client(ros, node)
    out = []
    for i in range(0, len(names), BATCH):
        res = ros._await(c.describe_parameters(names[i:i + BATCH]), 10.0)
        out.extend(res.descriptors)
    return out


def types(ros, node: str, names: list[str]) -> list[int]:
    c = client(ros, node)
    out = []
    for i in range(0, len(names), BATCH):
        out.extend(ros._await(c.get_parameter_types(names[i:i + BATCH]), 10.0).types)
    return out


def values(ros, node: str, names: list[str]) -> dict:
    from rclpy.parameter import parameter_value_to_python

    c = client(ros, node)
    out = {}
    for i in range(0, len(names), BATCH):
        res = ros._await(c.get_parameters(names[i:i + BATCH]), 10.0)
        for n, v in zip(names[i:i + BATCH], res.values):
            out[n] = (v.type, parameter_value_to_python(v))
    return out


def check_descriptors(ros, node: str, runtime: set[str], units: dict[str, str]) -> dict:
    names = sorted(ros.list_params(node))
    # Plant parameters exist for their plant only (b: falling_body).
    assert runtime - {"b", "mass_kg", "length_m", "gravity"} <= set(names), runtime - set(names)
    descs = describe(ros, node, names)
    assert [d.name for d in descs] == names
    tys = types(ros, node, names)
    vals = values(ros, node, names)
    by_name = {}
    for d, ty in zip(descs, tys):
        by_name[d.name] = d
        assert d.type != 0, f"{d.name}: no type"
        assert d.type == ty == vals[d.name][0], f"{d.name}: describe {d.type}, types {ty}, value {vals[d.name][0]}"
        if d.name in BUILTIN:
            continue
        assert d.description and "not implemented" not in d.description, f"{d.name}: {d.description!r}"
        assert d.read_only == (d.name not in runtime), f"{d.name}: read_only {d.read_only}"
        if d.name in units:
            assert units[d.name] in d.description, f"{d.name}: no unit in {d.description!r}"
    return by_name


def test_sim_parameters_are_described(stack, ros):
    stack.sim("--fallback", "damp")
    d = check_descriptors(ros, "/sim", SIM_RUNTIME, SIM_UNITS)
    r = d["command_timeout_ticks"].integer_range
    assert len(r) == 1 and (r[0].from_value, r[0].to_value) == (1, 1_000_000), r
    r = d["rate_hz"].floating_point_range
    assert len(r) == 1 and r[0].to_value == 100_000.0, r
    assert "zero" in d["fallback"].additional_constraints and "damp" in d["fallback"].additional_constraints
    assert "64" in d["failover"].additional_constraints


def test_controller_parameters_are_described(stack, ros):
    stack.controller("lqr")
    d = check_descriptors(ros, "/lqr", CTL_RUNTIME, CTL_UNITS)
    assert d["period_s"].read_only and d["law"].read_only
    assert "lqr" in d["law"].additional_constraints
    assert d["scenario"].read_only and "leg" in d["scenario"].additional_constraints
    assert "ode" in d["design_model"].additional_constraints


def test_all_sim_parameters_are_described_in_one_request(stack, ros):
    stack.sim()
    names = sorted(ros.list_params("/sim"))
    res = ros._await(client(ros, "/sim").describe_parameters(names), 10.0)
    assert [d.name for d in res.descriptors] == names


# -- ros2 param dump round trip ------------------------------------------------


def yaml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return "'" + v.replace("'", "''") + "'"
    if isinstance(v, (list, tuple)) or hasattr(v, "tolist"):
        return "[" + ", ".join(yaml_value(float(x)) for x in list(v)) + "]"
    raise AssertionError(f"unexpected value {v!r}")


def dump(ros, node: str, path: Path) -> Path:
    """What `ros2 param dump <node>` writes: `/<node>: ros__parameters: ...`."""
    names = sorted(ros.list_params(node))
    vals = values(ros, node, names)
    lines = [f"{node}:", "  ros__parameters:"]
    lines += [f"    {n}: {yaml_value(v)}" for n, (_, v) in vals.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_a_dump_of_the_running_sim_is_a_params_file_it_accepts(stack, ros, ros_factory, tmp_path):
    s = stack.sim("--rate-hz", "50", "--fallback", "damp", "--fallback-damping", "2.5")
    p = dump(ros, "/sim", tmp_path / "sim.yaml")
    s.stop()
    text = p.read_text()
    assert "joint_name" in text and "use_sim_time" in text, text
    s2 = stack.sim("--params-file", p, "--duration", "0.5")
    rc = s2.wait(30.0)
    assert rc == 0, f"sim refused its own dump ({rc}):\n{s2.output()}\n{text}"
    # A new observer: the first one's parameter client still knows the stopped sim.
    fresh = ros_factory(name="observer2")
    s3 = stack.sim("--params-file", p, "--scenario", "ankle", name="sim3")
    assert wait_until(lambda: _get(fresh, "/sim", "rate_hz") == 50.0, 15.0), s3.output()
    assert fresh.get_param("/sim", "fallback") == "damp"
    assert fresh.get_param("/sim", "fallback_damping") == 2.5
    s3.stop()


def test_a_dump_of_the_running_controller_is_a_params_file_it_accepts(stack, ros, ros_factory, tmp_path):
    c = stack.controller("lqr", "--rate-hz", "50", "--r", "0.5")
    p = dump(ros, "/lqr", tmp_path / "lqr.yaml")
    k = ros.get_param("/lqr", "k")
    c.stop()
    text = p.read_text()
    assert "period_s" in text and "law" in text and "controller_name" in text, text
    # The law comes from the file; the section is found by the node name.
    c2 = stack.start("lqr2", "controller_node", "--name", "lqr", "--params-file", p)
    fresh = ros_factory(name="observer2")
    assert wait_until(lambda: c2.alive() and _get(fresh, "/lqr", "period_s") is not None, 15.0), c2.output()
    assert fresh.get_param("/lqr", "period_s") == pytest.approx(1 / 50)
    assert list(fresh.get_param("/lqr", "k")) == pytest.approx(list(k))
    assert c2.alive(), c2.output()


def _get(ros, node, name):
    try:
        return ros.get_param(node, name, timeout=2.0)
    except TimeoutError:
        return None


# -- bounded refusals and params files ------------------------------------------


def test_names_in_parameters_are_bounded_and_never_echoed_whole(stack, ros):
    stack.sim()
    assert wait_until(lambda: _get(ros, "/sim", "failover") is not None, 15.0)
    for name, value in (("failover", "f" * 60_000), ("active_controller", "a" * 4_000),
                        ("failover", "not a name")):
        res = ros.set_param("/sim", name, value)
        assert not res.successful, f"{name} accepted {len(value)} chars"
        assert name in res.reason and len(res.reason) < 300, f"{len(res.reason)} chars: {res.reason[:120]}"
    assert ros.get_param("/sim", "failover") == ""
    res = ros.set_param("/sim", "command_timeout_ticks", 2 ** 40)
    assert not res.successful and "1..=1000000" in res.reason, res.reason


def run_bin(exe: str, *args, timeout: float = 20.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, ROS_DOMAIN_ID="0", RUST_LOG="info")
    return subprocess.run([str(binary(exe)), *map(str, args)], capture_output=True, text=True, timeout=timeout,
                          env=env, stdin=subprocess.DEVNULL)


def one_error_line(r: subprocess.CompletedProcess, exe: str) -> str:
    lines = [ln for ln in (r.stderr + r.stdout).splitlines() if ln.strip()]
    assert r.returncode == 2, f"{exe}: exit {r.returncode}: {lines[:5]}"
    assert len(lines) == 1 and lines[0].startswith(f"{exe}: error: "), lines[:5]
    return lines[0]


def test_an_endless_params_file_is_refused(require_bins):
    line = one_error_line(run_bin("sim_node", "--params-file", "/dev/zero", timeout=10.0), "sim_node")
    assert "/dev/zero" in line and "limit" in line, line


@pytest.mark.parametrize("text", [
    "sim: " + "[" * 100_000,
    "sim:\n  ros__parameters:\n    x: " + "{a: " * 100_000,
    "- " * 100_000 + "1",
], ids=["flow-sequences", "flow-mappings", "block-sequences"])
def test_deeply_nested_yaml_is_refused_at_once(require_bins, tmp_path, text):
    p = tmp_path / "deep.yaml"
    p.write_text(text)
    # The subprocess timeout bounds the refusal (it took 33 s before the depth check).
    line = one_error_line(run_bin("sim_node", "--params-file", p, timeout=10.0), "sim_node")
    assert "nested deeper" in line, line


def test_use_sim_time_true_is_refused_by_the_sim_with_a_reason(require_bins, tmp_path):
    p = tmp_path / "p.yaml"
    p.write_text("sim:\n  ros__parameters:\n    use_sim_time: true\n")
    line = one_error_line(run_bin("sim_node", "--params-file", p), "sim_node")
    assert "use_sim_time" in line and "/clock" in line, line


def test_an_lqr_rate_out_of_range_is_named_as_such(require_bins):
    line = one_error_line(run_bin("controller_node", "--law", "lqr", "--rate-hz", "1e9"), "controller_node")
    assert "rate_hz" in line and "must be in" in line and "stabilis" not in line, line


# -- the watchdog shows the current fallback --------------------------------------


def test_the_lost_error_names_the_fallback_set_at_run_time(stack, ros):
    lqr = stack.controller("lqr")
    sim = stack.sim("--active", "lqr")
    diags = ros.record("/diagnostics")
    assert wait_until(lambda: any(diag_values(d, "watchdog").get("state") == "ok" for d in diags.msgs()), 15.0)
    res = ros.set_param("/sim", "fallback", "damp")
    assert res.successful, res.reason
    lqr.kill()
    assert wait_until(lambda: any(level(diag_status(d, "watchdog")) == 2 for d in diags.msgs()), 10.0)
    err = next(d for d in diags.msgs() if level(diag_status(d, "watchdog")) == 2)
    msg = diag_status(err, "watchdog").message
    assert "fallback 'damp'" in msg and "zero" not in msg, msg
    assert diag_values(err, "watchdog")["fallback"] == "damp"
    sim.stop()
    assert "applying fallback 'damp'" in sim.output(), sim.output()[-2000:]


def test_waiting_diagnostics_describe_the_damp_fallback(stack, ros):
    stack.sim("--active", "nobody", "--fallback", "damp")
    diags = ros.record("/diagnostics")
    assert wait_until(lambda: any(diag_status(d, "watchdog") is not None for d in diags.msgs()), 15.0)
    st = diag_status(diags.msgs()[-1], "watchdog")
    assert "waiting for the first command" in st.message, st.message
    assert "damping" in st.message and "zero torque" not in st.message, st.message
