"""The live view: `viz` against a running sim + controllers.

Protocol level (a Python WebSocket client speaking the Foxglove WebSocket protocol): the
advertised channels and schemas, the message rate against the tick rate, late and abruptly
disconnecting clients that must not disturb the sim, bad client input refused while viz keeps
serving, and `--allow-publish` impulses reaching the sim. Browser level (headless Debian
Chromium over the DevTools protocol): the page draws the body, the body moves after a push from
the page, and a switch from the page changes `/active_controller`.
"""

from __future__ import annotations

import io
import json
import os
import re
import shutil
import socket
import struct
import subprocess
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from harness import bin_dir, controller_of, diag_values, wait_until

websockets = pytest.importorskip("websockets", reason="tests/requirements.txt: websockets")
from websockets.sync.client import connect  # noqa: E402

SUBPROTOCOL = "foxglove.sdk.v1"
RATE_HZ = 30.0
TOPICS = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/joint_command": "sensor_msgs/msg/JointState",
    "/active_controller": "std_msgs/msg/String",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/viz/scene": "foxglove.SceneUpdate",
}
SPHERE_RGB = (217, 84, 26)  # scene.rs: the ankle sphere's colour (0.85, 0.33, 0.1)


# -- helpers -----------------------------------------------------------------------------------


class Viz:
    """A running viz: its WebSocket and HTTP addresses, parsed from its `VIZ ...` line."""

    def __init__(self, proc, ws_url: str, http_url: str):
        self.proc, self.ws_url, self.http_url = proc, ws_url, http_url

    def client(self, **kw):
        return connect(self.ws_url, subprotocols=[SUBPROTOCOL], max_size=None, open_timeout=10, **kw)

    def post(self, path: str, body: bytes, headers=None) -> tuple[int, dict]:
        headers = headers if headers is not None else {"Content-Type": "application/json"}
        req = urllib.request.Request(self.http_url.rstrip("/") + path, data=body, method="POST", headers=headers)
        try:
            with urllib.request.urlopen(req, timeout=15) as r:
                return r.status, json.loads(r.read())
        except urllib.error.HTTPError as e:
            return e.code, json.loads(e.read())


def start_viz(stack, *args) -> Viz:
    if not (bin_dir() / "viz").is_file():
        msg = f"{bin_dir() / 'viz'} is not built (cargo build --release -p viz)"
        if os.environ.get("STACK_REQUIRE_BINS"):
            pytest.fail(msg)
        pytest.skip(msg)
    p = stack.start("viz", "viz", "--port", "0", "--http-port", "0", *args)
    found = {}

    def ready():
        m = re.search(r"^VIZ (ws://\S+) (http://\S+)$", p.output(), re.M)
        if m:
            found["m"] = m
        return bool(m) or not p.alive()

    assert wait_until(ready, 20.0) and "m" in found, f"viz did not start:\n{p.output()}"
    return Viz(p, found["m"].group(1), found["m"].group(2))


def start_loop(stack, ros, controllers=("lqr",), active="lqr"):
    for c in controllers:
        stack.controller(c)
    stack.sim("--active", active)
    cmds = ros.record("/joint_command")
    assert wait_until(lambda: set(controllers) <= {controller_of(m) for m in cmds.msgs()}, 20.0)
    diags = ros.record("/diagnostics")
    assert wait_until(
        lambda: any(diag_values(d, "watchdog").get("state") == "ok" for d in diags.msgs()), 15.0
    ), "active controller never in charge"
    return diags


def handshake(ws) -> tuple[dict, dict[str, dict]]:
    """serverInfo and the advertised channels by topic."""
    info = json.loads(ws.recv(timeout=10))
    assert info["op"] == "serverInfo", info
    channels: dict[str, dict] = {}
    deadline = time.monotonic() + 10
    while set(TOPICS) - set(channels) and time.monotonic() < deadline:
        m = ws.recv(timeout=10)
        if isinstance(m, str) and json.loads(m)["op"] == "advertise":
            for c in json.loads(m)["channels"]:
                channels[c["topic"]] = c
    return info, channels


def subscribe(ws, channels: dict[str, dict], topics=TOPICS) -> dict[int, str]:
    subs = {c["id"]: t for t, c in channels.items() if t in topics}
    ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": i, "channelId": i} for i in subs]}))
    return subs


def collect(ws, subs: dict[int, str], seconds: float, delays_ns: dict[str, list] | None = None):
    """(messages by topic, status messages) received within `seconds`; with `delays_ns`, also
    each frame's receive wall time minus its log time (the sim's publish time), by topic."""
    got: dict[str, list] = {t: [] for t in subs.values()}
    statuses = []
    end = time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        try:
            m = ws.recv(timeout=left)
        except TimeoutError:
            break
        if isinstance(m, bytes):
            assert m[0] == 1, "server binary op is message data"
            (sub, log_time_ns) = struct.unpack_from("<IQ", m, 1)
            got[subs[sub]].append(json.loads(m[13:]))
            if delays_ns is not None:
                delays_ns.setdefault(subs[sub], []).append(time.time_ns() - log_time_ns)
        else:
            j = json.loads(m)
            if j["op"] == "status":
                statuses.append(j)
    return got, statuses


def sim_counter(diags, status: str, key: str) -> int | None:
    msgs = diags.msgs()
    for d in reversed(msgs):
        v = diag_values(d, status).get(key)
        if v is not None:
            return int(v)
    return None


def disturbance(diags) -> int:
    return (sim_counter(diags, "commands", "stale_ticks") or 0) + (sim_counter(diags, "loop", "overruns") or 0)


def next_diag(diags, timeout=5.0):
    n = len(diags.msgs())
    assert wait_until(lambda: len(diags.msgs()) > n, timeout), "no /diagnostics"


def assert_serving(viz: Viz):
    with viz.client() as ws:
        _, ch = handshake(ws)
        got, _ = collect(ws, subscribe(ws, ch, ["/joint_states"]), 1.0)
        assert len(got["/joint_states"]) > 5, "viz stopped serving states"
    assert viz.proc.alive()


# -- protocol-level tests ----------------------------------------------------------------------


def test_channels_schemas_and_rate(stack, ros):
    start_loop(stack, ros)
    viz = start_viz(stack)
    with viz.client() as ws:
        info, channels = handshake(ws)
        assert "clientPublish" not in info["capabilities"], "read-only by default"
        assert set(TOPICS) <= set(channels), channels.keys()
        for topic, schema_name in TOPICS.items():
            c = channels[topic]
            assert (c["encoding"], c["schemaName"], c["schemaEncoding"]) == ("json", schema_name, "jsonschema")
            schema = json.loads(c["schema"])
            assert schema["title"] == schema_name and schema["type"] == "object"
        window = 4.0
        delays: dict[str, list] = {}
        got, _ = collect(ws, subscribe(ws, channels), window, delays)
    states, scenes = got["/joint_states"], got["/viz/scene"]
    # Frames carry the sim's publish wall time as log time (not sim time, not viz's).
    d = sorted(delays["/joint_states"])
    assert all(-1e9 < x < 5e9 for x in d), (d[0], d[-1])
    print(f"sim publish -> WebSocket frame: p50 {d[len(d) // 2] / 1e3:.0f} us, "
          f"p99 {d[int(len(d) * 0.99)] / 1e3:.0f} us over {len(d)} states")
    print(f"over {window} s: {len(states)} states, {len(scenes)} scenes (tick {RATE_HZ} Hz)")
    for name, msgs in (("states", states), ("scenes", scenes)):
        rate = len(msgs) / window
        assert 0.5 * RATE_HZ <= rate <= 1.5 * RATE_HZ, f"{name}: {rate:.1f} Hz vs tick {RATE_HZ} Hz"
    s = states[-1]
    assert s["name"] == ["ankle"] and len(s["position"]) == 1 and len(s["effort"]) == 1
    ent = scenes[-1]["entities"][0]
    assert ent["frame_id"] == "world" and len(ent["spheres"]) == 1 and len(ent["cylinders"]) == 1
    # The sphere sits length_m (the sim's parameter: 1 m) from the anchor.
    p = ent["spheres"][0]["pose"]["position"]
    assert abs(((p["x"]) ** 2 + (p["z"] - 0.1) ** 2) ** 0.5 - 1.0) < 1e-9
    assert {controller_of(m["header"]["frame_id"]) for m in got["/joint_command"]} == {"lqr"}
    assert got["/active_controller"] and got["/active_controller"][-1]["data"] == "lqr"


def test_late_and_abrupt_clients_do_not_disturb_the_sim(stack, ros):
    diags = start_loop(stack, ros)
    viz = start_viz(stack)
    window_s = 4.0
    # A quiet window (viz running, no client): the tick grid's misses on this machine anyway.
    next_diag(diags)
    quiet0 = disturbance(diags)
    time.sleep(window_s)
    next_diag(diags)
    quiet = disturbance(diags) - quiet0
    ticks0 = sim_counter(diags, "loop", "ticks")
    # The same window with client churn: late subscribers, a client that never reads, and
    # clients that vanish without a close frame.
    base = disturbance(diags)
    end = time.monotonic() + window_s
    stuck = viz.client()
    _, ch = handshake(stuck)
    subscribe(stuck, ch)  # and never read again
    while time.monotonic() < end:
        ws = viz.client()
        _, ch = handshake(ws)
        got, _ = collect(ws, subscribe(ws, ch), 0.3)
        assert got["/joint_states"], "a late client gets states"
        ws.socket.shutdown(socket.SHUT_RDWR)  # abrupt: no close handshake
        ws.socket.close()
    next_diag(diags)
    churn = disturbance(diags) - base
    ticks = sim_counter(diags, "loop", "ticks") - ticks0
    stuck.socket.close()
    print(f"ticks {ticks} in {window_s} s of churn; stale ticks + overruns: quiet {quiet}, churn {churn}")
    # Ticks go on at the rate, and the churn adds no stale ticks or overruns beyond what a quiet
    # window of the same length has (a 2-core machine shared with builds misses a few anyway).
    assert ticks >= 0.5 * RATE_HZ * window_s, ticks
    assert churn <= quiet + 2, f"stale ticks + overruns: {churn} with client churn, {quiet} quiet"
    assert_serving(viz)


def test_bad_client_input_is_refused_and_viz_keeps_serving(stack, ros):
    diags = start_loop(stack, ros)
    viz = start_viz(stack)
    next_diag(diags)
    applied0 = sim_counter(diags, "impulses", "applied")
    with viz.client() as ws:
        _, ch = handshake(ws)
        ws.send("this is not json")
        ws.send(b"\x01\x00")  # truncated binary frame
        ws.send(b"\xff" + os.urandom(64))  # unknown binary op
        ws.send(b"\x01" + struct.pack("<I", 4242) + b"{}")  # data on a channel never advertised
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 9, "channelId": 999999}]}))
        ws.send(b"\x01" + struct.pack("<I", 7) + b"x" * (8 << 20))  # 8 MiB
        # A publish without --allow-publish: the advertisement is refused, its data too.
        ws.send(json.dumps({"op": "advertise", "channels": [
            {"id": 1, "topic": "/impulse", "encoding": "json", "schemaName": "geometry_msgs/msg/WrenchStamped"}]}))
        ws.send(b"\x01" + struct.pack("<I", 1) + json.dumps({"wrench": {"torque": {"y": 5}}}).encode())
        _, statuses = collect(ws, {}, 2.0)
    errors = [s["message"] for s in statuses if s["level"] == 2]
    assert any("clientPublish" in e for e in errors), errors
    assert any("Unknown channel" in e for e in errors), errors
    assert len(errors) >= 4, errors
    # The HTTP side: malformed and refused switch requests.
    assert viz.post("/api/active_controller", b"garbage")[0] == 400
    assert viz.post("/api/active_controller", b'{"name": "a b; rm"}')[0] == 400
    # Refused before its body is read; the response must still reach the client (no reset).
    for size in (100_000, 2_000_000):
        assert viz.post("/api/active_controller", b"x" * size)[0] == 413, size
    # A cross-site POST (another page in the user's browser) and a non-JSON one are refused.
    assert viz.post("/api/active_controller", b'{"name": "lqr"}',
                    {"Content-Type": "application/json", "Origin": "http://evil.example"})[0] == 403
    assert viz.post("/api/active_controller", b'{"name": "lqr"}', {"Content-Type": "text/plain"})[0] == 415
    status, answer = viz.post("/api/active_controller", b'{"name": "ghost"}')
    assert status == 200 and answer["successful"] is False and "ghost" in answer["reason"], answer
    next_diag(diags)
    assert sim_counter(diags, "impulses", "applied") == applied0, "nothing reached the sim"
    assert "refused" in viz.proc.output() or "Unknown channel" in viz.proc.output()
    assert_serving(viz)


def test_allow_publish_forwards_valid_impulses_only(stack, ros):
    diags = start_loop(stack, ros)
    viz = start_viz(stack, "--allow-publish", "--max-impulse-nm", "10")
    next_diag(diags)
    applied0 = sim_counter(diags, "impulses", "applied")
    with viz.client() as ws:
        info, _ = handshake(ws)
        assert "clientPublish" in info["capabilities"]
        ws.send(json.dumps({"op": "advertise", "channels": [
            {"id": 1, "topic": "/impulse", "encoding": "json", "schemaName": "geometry_msgs/msg/WrenchStamped"},
            {"id": 2, "topic": "/joint_command", "encoding": "json", "schemaName": "sensor_msgs/msg/JointState"}]}))
        time.sleep(0.3)

        def data(channel, obj) -> bytes:
            return b"\x01" + struct.pack("<I", channel) + json.dumps(obj).encode()

        ws.send(data(1, {"wrench": {"torque": {"y": 50}}}))  # over --max-impulse-nm
        ws.send(data(1, {"wrench": {"force": {"x": 1}, "torque": {"y": 1}}}))  # a force
        ws.send(data(1, {"header": {"frame_id": "x" * 1000}, "wrench": {"torque": {"y": 1}}}))
        ws.send(b"\x01" + struct.pack("<I", 1) + b"\x00garbage")
        ws.send(b"\x01" + struct.pack("<I", 1) + b" " * 100_000)  # huge payload
        ws.send(data(2, {"effort": [100.0]}))  # any other topic
        ws.send(data(1, {"header": {"frame_id": "world"}, "wrench": {"torque": {"y": 2.0}}}))
        ws.send(data(1, {"header": {"frame_id": "nowhere"}, "wrench": {"torque": {"y": 2.0}}}))  # no such link
        _, statuses = collect(ws, {}, 1.5)
    assert len([s for s in statuses if s["level"] == 2]) >= 7, statuses  # 6 bad data + 1 advert
    assert wait_until(lambda: (sim_counter(diags, "impulses", "applied") or 0) >= applied0 + 1, 10.0)
    next_diag(diags)
    next_diag(diags)
    assert sim_counter(diags, "impulses", "applied") == applied0 + 1, "only the valid impulse"
    assert_serving(viz)


# -- browser test ------------------------------------------------------------------------------


class Browser:
    """Headless Chromium driven over the DevTools protocol (CDP) with `websockets`."""

    def __init__(self, logdir: Path):
        exe = shutil.which("chromium") or shutil.which("chromium-browser")
        self.profile = Path(tempfile.mkdtemp(prefix="viz-chromium-"))
        self.log = open(logdir / "chromium.log", "w")
        self.proc = subprocess.Popen(
            [exe, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
             "--no-first-run", "--remote-debugging-port=0", f"--user-data-dir={self.profile}",
             "--window-size=1200,900", "about:blank"],
            stdout=self.log, stderr=subprocess.STDOUT, start_new_session=True)
        port_file = self.profile / "DevToolsActivePort"
        assert wait_until(lambda: port_file.exists() and port_file.read_text().count("\n") >= 1, 30.0)
        port = int(port_file.read_text().split()[0])
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as r:
            page = next(t for t in json.loads(r.read()) if t["type"] == "page")
        self.ws = connect(page["webSocketDebuggerUrl"], max_size=None, open_timeout=10)
        self.next_id = 0

    def call(self, method: str, **params):
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            m = json.loads(self.ws.recv(timeout=30))
            if m.get("id") == self.next_id:
                assert "error" not in m, m
                return m["result"]

    def eval(self, expr: str):
        r = self.call("Runtime.evaluate", expression=expr, returnByValue=True, awaitPromise=True)
        return r["result"].get("value")

    def screenshot(self, element_id: str | None = None) -> bytes:
        import base64

        params = {"format": "png"}
        if element_id:
            rect = self.eval(f"(() => {{ const r = document.getElementById('{element_id}')"
                             ".getBoundingClientRect(); return [r.x, r.y, r.width, r.height]; })()")
            params["clip"] = {"x": rect[0], "y": rect[1], "width": rect[2], "height": rect[3], "scale": 1}
        return base64.b64decode(self.call("Page.captureScreenshot", **params)["data"])

    def close(self):
        try:
            self.ws.close()
        finally:
            os.killpg(self.proc.pid, 9)
            self.proc.wait(5)
            self.log.close()
            shutil.rmtree(self.profile, ignore_errors=True)


def sphere_centroid(png: bytes) -> tuple[float, float, int]:
    """Centroid (x, y) and count of the pixels of the sphere's colour."""
    from PIL import Image

    img = Image.open(io.BytesIO(png)).convert("RGB")
    xs = ys = n = 0
    for i, (r, g, b) in enumerate(img.getdata()):
        if abs(r - SPHERE_RGB[0]) < 25 and abs(g - SPHERE_RGB[1]) < 25 and abs(b - SPHERE_RGB[2]) < 25:
            x, y = i % img.width, i // img.width
            xs, ys, n = xs + x, ys + y, n + 1
    return (xs / n, ys / n, n) if n else (float("nan"), float("nan"), 0)


def test_browser_page_draws_pushes_and_switches(stack, ros):
    if not (shutil.which("chromium") or shutil.which("chromium-browser")):
        pytest.skip("chromium is not installed (launch_scripts/setup.sh installs it)")
    pytest.importorskip("PIL", reason="Pillow decodes the screenshots")
    diags = start_loop(stack, ros, controllers=("lqr", "open_loop"))
    active = ros.record("/active_controller")
    viz = start_viz(stack, "--allow-publish")
    browser = Browser(stack.logdir)
    try:
        browser.call("Page.navigate", url=viz.http_url)
        assert wait_until(lambda: (browser.eval("state.count") or 0) > 60, 20.0), "page gets no messages"
        assert wait_until(lambda: browser.eval(
            "!!document.getElementById('ctl-open_loop') && !!document.getElementById('ctl-lqr')"), 10.0)
        upright = browser.screenshot("body")
        x0, y0, n0 = sphere_centroid(upright)
        assert n0 > 50, f"the body is not drawn ({n0} sphere pixels)"

        # A name the sim refuses: the page shows the sim's reason.
        browser.eval("document.getElementById('ctl-input').value = 'ghost';"
                     "document.getElementById('ctl-go').click()")
        assert wait_until(lambda: "ghost" in (browser.eval("document.getElementById('reply').textContent") or "")
                          and browser.eval("document.getElementById('reply').className") == "refused", 15.0)
        # A switch from the page reaches the sim: rclpy sees /active_controller change.
        browser.eval("document.getElementById('ctl-open_loop').click()")
        assert wait_until(lambda: any(m.data == "open_loop" for m in active.msgs()), 15.0), \
            [m.data for m in active.msgs()]
        assert wait_until(lambda: browser.eval("document.getElementById('active').textContent") == "open_loop", 10.0)

        # Push from the page with nobody balancing: the body falls over to +x (θ grows).
        next_diag(diags)
        applied0 = sim_counter(diags, "impulses", "applied")
        browser.eval("document.getElementById('push-pos').click()")
        assert wait_until(lambda: (sim_counter(diags, "impulses", "applied") or 0) > applied0, 10.0), \
            "the page's impulse did not reach the sim"
        time.sleep(3.0)
        fallen = browser.screenshot("body")
        x1, y1, n1 = sphere_centroid(fallen)
        (stack.logdir / "viz_body_upright.png").write_bytes(upright)
        (stack.logdir / "viz_body_fallen.png").write_bytes(fallen)
        page = browser.screenshot()
        (stack.logdir / "viz_page.png").write_bytes(page)
        if os.environ.get("STACK_VIZ_SCREENSHOT"):
            Path(os.environ["STACK_VIZ_SCREENSHOT"]).write_bytes(page)
        assert n1 > 50, "the body is still drawn"
        assert x1 - x0 > 40 and y1 - y0 > 40, f"the sphere did not fall to +x: {(x0, y0)} -> {(x1, y1)}"
    finally:
        browser.close()
