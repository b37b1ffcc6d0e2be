// viz's page: speaks the subset of the Foxglove WebSocket protocol (subprotocol
// "foxglove.sdk.v1") it needs — subscribe to JSON channels, decode message data, advertise and
// publish on /impulse when the server offers clientPublish — and draws the body (from the
// foxglove.SceneUpdate on /viz/scene) and a scrolling θ/τ plot (from /joint_states).
// Controller switches go to viz's HTTP endpoint, which asks the sim's parameter service.
"use strict";

const WANTED = ["/joint_states", "/joint_command", "/active_controller", "/diagnostics", "/viz/scene"];
const PLOT_WINDOW_S = 10;
const IMPULSE_CHANNEL_ID = 1;
const $ = (id) => document.getElementById(id);

const state = {
  ws: null,
  subs: new Map(),          // subscription id -> topic
  canPublish: false,
  impulseAdvertised: false,
  scene: null,
  view: null,               // fixed after the first scene: {cx, cz, scale}
  samples: [],              // {t, theta, tau}
  controllers: new Set(),
  active: "",
  count: 0,
};

function setStatus(text) { $("status").textContent = text; }

function connect(cfg) {
  const ws = new WebSocket(`ws://${location.hostname}:${cfg.ws_port}`, ["foxglove.sdk.v1"]);
  ws.binaryType = "arraybuffer";
  state.ws = ws;
  ws.onopen = () => setStatus("connected");
  ws.onclose = () => { setStatus("disconnected — retrying"); setTimeout(() => connect(cfg), 1000); };
  ws.onmessage = (ev) => (typeof ev.data === "string" ? onText(JSON.parse(ev.data)) : onBinary(ev.data));
}

function onText(msg) {
  if (msg.op === "serverInfo") {
    state.canPublish = (msg.capabilities || []).includes("clientPublish");
    updatePushButtons();
  } else if (msg.op === "advertise") {
    const subscriptions = [];
    for (const ch of msg.channels) {
      if (WANTED.includes(ch.topic) && ch.encoding === "json") {
        const id = ch.id;  // one subscription per channel: reuse the channel id
        state.subs.set(id, ch.topic);
        subscriptions.push({ id, channelId: ch.id });
      }
    }
    if (subscriptions.length) state.ws.send(JSON.stringify({ op: "subscribe", subscriptions }));
  } else if (msg.op === "status") {
    $("push-note").textContent = `server: ${msg.message}`;
  }
}

function onBinary(buf) {
  const view = new DataView(buf);
  if (view.byteLength < 13 || view.getUint8(0) !== 1) return;  // 1 = message data
  const topic = state.subs.get(view.getUint32(1, true));
  if (!topic) return;
  let msg;
  try { msg = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 13))); } catch (e) { return; }
  state.count++;
  if (topic === "/joint_states") onState(msg);
  else if (topic === "/viz/scene") state.scene = msg;
  else if (topic === "/joint_command") onCommand(msg);
  else if (topic === "/active_controller") onActive(msg.data);
  else if (topic === "/diagnostics") onDiagnostics(msg);
}

function onState(msg) {
  const t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9;
  const theta = msg.position[0], tau = msg.effort[0];
  const s = state.samples;
  if (s.length && t < s[s.length - 1].t) s.length = 0;  // the sim was reset
  s.push({ t, theta, tau });
  while (s.length && s[0].t < t - PLOT_WINDOW_S) s.shift();
  $("time").textContent = t.toFixed(2);
  $("theta").textContent = theta == null ? "–" : theta.toFixed(4);
  $("torque").textContent = tau == null ? "–" : tau.toFixed(3);
  $("count").textContent = state.count;
}

function onCommand(msg) {
  // frame_id is `<controller>` or `<controller>@<sim instance>`.
  const name = msg.header.frame_id.split("@")[0];
  if (name && !state.controllers.has(name) && state.controllers.size < 16) {
    state.controllers.add(name);
    renderControllers();
  }
}

function onActive(name) {
  state.active = name;
  $("active").textContent = name || "(fallback)";
  renderControllers();
}

function onDiagnostics(msg) {
  $("diag").textContent = msg.status.map((s) => `${s.name}: ${s.message}`).join(" · ");
}

function renderControllers() {
  const box = $("controllers");
  box.replaceChildren();
  for (const name of [...state.controllers].sort()) {
    const b = document.createElement("button");
    b.id = `ctl-${name}`;
    b.textContent = name;
    if (name === state.active) b.className = "active";
    b.onclick = () => switchTo(name);
    box.appendChild(b);
  }
}

async function switchTo(name) {
  const reply = $("reply");
  reply.className = "";
  reply.textContent = `switching to ${name || "(fallback)"}…`;
  try {
    const r = await fetch("/api/active_controller", {
      method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify({ name }),
    });
    const v = await r.json();
    if (r.ok && v.successful) { reply.className = "ok"; reply.textContent = `sim: now ${name || "(fallback)"}`; }
    else { reply.className = "refused"; reply.textContent = `refused: ${v.reason || v.error}`; }
  } catch (e) {
    reply.className = "refused"; reply.textContent = `error: ${e}`;
  }
}

function updatePushButtons() {
  for (const id of ["push-neg", "push-pos"]) $(id).disabled = !state.canPublish;
  $("push-note").textContent = state.canPublish ? "" : "read-only (start viz with --allow-publish to push)";
}

function push(sign) {
  if (!state.canPublish || !state.ws || state.ws.readyState !== WebSocket.OPEN) return;
  if (!state.impulseAdvertised) {
    state.ws.send(JSON.stringify({ op: "advertise", channels: [{
      id: IMPULSE_CHANNEL_ID, topic: "/impulse", encoding: "json",
      schemaName: "geometry_msgs/msg/WrenchStamped" }] }));
    state.impulseAdvertised = true;
  }
  const nm = sign * Math.abs(parseFloat($("push-nm").value) || 0);
  const payload = new TextEncoder().encode(JSON.stringify({
    header: { frame_id: "world" }, wrench: { torque: { x: 0, y: nm, z: 0 } } }));
  const frame = new Uint8Array(5 + payload.length);
  frame[0] = 1;  // client message data
  new DataView(frame.buffer).setUint32(1, IMPULSE_CHANNEL_ID, true);
  frame.set(payload, 5);
  state.ws.send(frame);
}

// --- drawing -------------------------------------------------------------------------------

function primitives(scene) {
  const out = [];
  for (const e of (scene && scene.entities) || []) {
    // Back to front: blocks, then rods, then spheres on top.
    for (const c of e.cubes || []) out.push({ kind: "cube", ...c });
    for (const c of e.cylinders || []) out.push({ kind: "cylinder", ...c });
    for (const s of e.spheres || []) out.push({ kind: "sphere", ...s });
  }
  return out;
}

// Side view (x right, z up) of the x–z plane; the view is fixed by the first scene's extent.
function fixView(prims, canvas) {
  let r = 0.1, below = false;
  for (const p of prims) {
    const q = p.pose.position, ext = Math.hypot(q.x, q.z) + Math.max(p.size.x, p.size.z);
    r = Math.max(r, ext);
    if (q.z < 0) below = true;
  }
  const zlo = below ? -r : -0.1 * r;
  const scale = Math.min(canvas.width / (2 * r), canvas.height / (r - zlo)) * 0.95;
  return { cx: canvas.width / 2, cz: canvas.height - (-zlo) * scale - (canvas.height - (r - zlo) * scale) / 2, scale, ground: !below };
}

function colour(c) {
  return c ? `rgba(${Math.round(c.r * 255)},${Math.round(c.g * 255)},${Math.round(c.b * 255)},${c.a})` : "#888";
}

function drawBody() {
  const canvas = $("body"), g = canvas.getContext("2d");
  g.clearRect(0, 0, canvas.width, canvas.height);
  const prims = primitives(state.scene);
  if (!prims.length) return;
  if (!state.view) state.view = fixView(prims, canvas);
  const v = state.view;
  const X = (x) => v.cx + x * v.scale, Z = (z) => v.cz - z * v.scale;
  if (v.ground) {
    g.strokeStyle = "#997"; g.lineWidth = 2;
    g.beginPath(); g.moveTo(0, Z(0)); g.lineTo(canvas.width, Z(0)); g.stroke();
  }
  for (const p of prims) {
    const pos = p.pose.position, q = p.pose.orientation;
    g.fillStyle = g.strokeStyle = colour(p.color);
    if (p.kind === "sphere") {
      g.beginPath(); g.arc(X(pos.x), Z(pos.z), (p.size.x / 2) * v.scale, 0, 2 * Math.PI); g.fill();
    } else if (p.kind === "cylinder") {
      // R(q)·ẑ projected on x–z.
      const dx = 2 * (q.x * q.z + q.w * q.y), dz = 1 - 2 * (q.x * q.x + q.y * q.y), h = p.size.z / 2;
      g.lineWidth = Math.max(2, p.size.x * v.scale); g.lineCap = "round";
      g.beginPath(); g.moveTo(X(pos.x - dx * h), Z(pos.z - dz * h)); g.lineTo(X(pos.x + dx * h), Z(pos.z + dz * h)); g.stroke();
    } else {
      const angle = 2 * Math.atan2(q.y, q.w);
      g.save(); g.translate(X(pos.x), Z(pos.z)); g.rotate(angle);
      g.fillRect((-p.size.x / 2) * v.scale, (-p.size.z / 2) * v.scale, p.size.x * v.scale, p.size.z * v.scale);
      g.restore();
    }
  }
}

function drawPlot() {
  const canvas = $("plot"), g = canvas.getContext("2d"), W = canvas.width, H = canvas.height;
  g.clearRect(0, 0, W, H);
  const s = state.samples;
  const left = 60, right = W - 60, top = 20, bottom = H - 25;
  g.strokeStyle = "#ccc"; g.lineWidth = 1; g.strokeRect(left, top, right - left, bottom - top);
  g.beginPath(); g.moveTo(left, (top + bottom) / 2); g.lineTo(right, (top + bottom) / 2); g.stroke();
  if (s.length < 2) return;
  const t1 = s[s.length - 1].t, t0 = t1 - PLOT_WINDOW_S;
  const span = (key, min) => Math.max(min, ...s.map((p) => Math.abs(p[key] || 0)));
  const series = [
    { key: "theta", colour: "#d5501a", label: "θ (rad)", max: span("theta", 0.01), x: 4, align: "left" },
    { key: "tau", colour: "#2a62b0", label: "τ (N·m)", max: span("tau", 0.1), x: W - 4, align: "right" },
  ];
  const T = (t) => left + ((t - t0) / PLOT_WINDOW_S) * (right - left);
  for (const ser of series) {
    const Y = (y) => (top + bottom) / 2 - (y / ser.max) * ((bottom - top) / 2);
    g.strokeStyle = ser.colour; g.lineWidth = 1.5; g.beginPath();
    let started = false;
    for (const p of s) {
      const y = p[ser.key];
      if (y == null) { started = false; continue; }
      if (started) g.lineTo(T(p.t), Y(y)); else g.moveTo(T(p.t), Y(y));
      started = true;
    }
    g.stroke();
    g.fillStyle = ser.colour; g.textAlign = ser.align; g.font = "12px sans-serif";
    g.fillText(`${ser.label} ±${ser.max.toPrecision(2)}`, ser.x, 14);
  }
  g.fillStyle = "#555"; g.textAlign = "center";
  g.fillText(`last ${PLOT_WINDOW_S} s (sim time ${t1.toFixed(1)} s)`, (left + right) / 2, H - 6);
}

function frame() { drawBody(); drawPlot(); requestAnimationFrame(frame); }

async function main() {
  $("push-neg").onclick = () => push(-1);
  $("push-pos").onclick = () => push(+1);
  $("ctl-go").onclick = () => switchTo($("ctl-input").value.trim());
  updatePushButtons();
  const cfg = await (await fetch("/config.json")).json();
  $("push-nm").max = cfg.max_impulse_nm;
  connect(cfg);
  requestAnimationFrame(frame);
}

main();
