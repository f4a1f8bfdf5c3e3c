// The teach pendant page: state over a WebSocket, commands over the same socket (quick ones) or fetch.
// Safety on this side: heartbeats every 100 ms while the page lives; jog buttons repeat while held and
// release on pointer up, cancel, blur or a hidden page; Stop goes over both the socket and HTTP.
"use strict";

const AXES = ["J1", "J2", "J3", "J4", "J5", "Grip"];
const GRIPPER = 5;
const REPEAT_MS = 100;
let ws = null, client = null, limits = null, last = null;
let jogTimer = null, jogHeld = null;
const editing = new Set();  // axes whose slider or box the user is touching: the readout leaves them alone

const $ = (id) => document.getElementById(id);
const send = (msg) => { if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify(msg)); };

// Each value in a box of its own fixed width: the readout wraps by the number of values, never by their
// digits, so a pose with longer numbers ("-40.0" for "0.0") cannot grow the table and move the page.
function showValues(cell, values) {
  if (cell.children.length !== values.length) {
    cell.replaceChildren(...values.flatMap((_, i) => (i ? [" ", document.createElement("span")]
                                                          : [document.createElement("span")])));
  }
  values.forEach((v, i) => { cell.children[i].textContent = v.toFixed(1); });
}

async function api(path, body, raw) {
  const opts = { method: "POST", headers: {} };
  if (raw !== undefined) { opts.body = raw; opts.headers["Content-Type"] = "application/octet-stream"; }
  else { opts.body = JSON.stringify({ client, ...(body || {}) }); opts.headers["Content-Type"] = "application/json"; }
  const r = await fetch(path, opts);
  const data = await r.json().catch(() => ({}));
  if (!r.ok) throw new Error(data.error || `${r.status} ${r.statusText}`);
  return data;
}

// Errors go to their own line under the header (the state pushed every 50 ms rewrites the reason), and stay
// until the user's next action or MESSAGE_MS, whichever comes first.
const MESSAGE_MS = 8000;
let messageTimer = null, messageShownAt = 0;
function showError(e) {
  const box = $("message");
  box.textContent = String((e && e.message) || e);
  box.hidden = false;
  messageShownAt = Date.now();
  clearTimeout(messageTimer);
  messageTimer = setTimeout(clearMessage, MESSAGE_MS);
  restoreBoxes();
}
function clearMessage() { clearTimeout(messageTimer); $("message").hidden = true; $("message").textContent = ""; }
for (const ev of ["pointerdown", "keydown"]) {
  document.addEventListener(ev, () => { if (Date.now() - messageShownAt > 300) clearMessage(); }, true);
}
// A refused number means the typed value is not where the arm is: show the arm's real value again.
function restoreBoxes() {
  if (!last || !limits) return;
  [...last.joints, last.gripper].forEach((v, i) => { editing.delete(i); $(`n${i}`).value = v.toFixed(1); });
}

// ---------------------------------------------------------------- connection
function connect() {
  const proto = location.protocol === "https:" ? "wss" : "ws";
  ws = new WebSocket(`${proto}://${location.host}/ws`);
  ws.onmessage = (ev) => {
    const msg = JSON.parse(ev.data);
    if (msg.type === "hello") { client = msg.client; lastSeq = 0; if (!limits) build(msg.limits); }
    else if (msg.type === "state") render(msg);
    else if (msg.type === "error") showError(msg.error);
  };
  ws.onclose = () => { $("state").textContent = "disconnected"; $("state").className = "state fault"; setTimeout(connect, 1000); };
}
setInterval(() => send({ type: "heartbeat" }), REPEAT_MS);

// ---------------------------------------------------------------- axes: sliders, boxes, jog buttons
function build(l) {
  limits = l;
  $("tool-cap").textContent = l.manual_tool_speed_mm_s;
  const rows = $("axis-rows");
  AXES.forEach((name, i) => {
    const lim = i === GRIPPER ? l.gripper : l.joints[i];
    const row = document.createElement("div");
    row.className = "axis";
    row.innerHTML = `<label for="s${i}">${name}</label>
      <button class="jog manual" data-axis="${i}" data-dir="-1" data-testid="jog-${i}-minus" aria-label="${name} minus">−</button>
      <input id="s${i}" class="manual" type="range" min="${lim.lower}" max="${lim.upper}" step="0.5" data-testid="slider-${i}">
      <input id="n${i}" class="manual" type="number" min="${lim.lower}" max="${lim.upper}" step="0.1" data-testid="number-${i}">
      <button class="jog manual" data-axis="${i}" data-dir="1" data-testid="jog-${i}-plus" aria-label="${name} plus">+</button>`;
    rows.appendChild(row);
    const slider = row.querySelector("input[type=range]"), box = row.querySelector("input[type=number]");
    slider.addEventListener("pointerdown", () => editing.add(i));
    slider.addEventListener("pointerup", () => setTimeout(() => editing.delete(i), 300));
    slider.addEventListener("input", () => { box.value = slider.value; moveAxis(i, slider.value); });
    slider.addEventListener("change", () => { moveAxis(i, slider.value, true); setTimeout(() => editing.delete(i), 300); });
    // The readout leaves a box alone only while the user types in it; once entered, it follows the arm.
    box.addEventListener("input", () => editing.add(i));
    box.addEventListener("blur", () => editing.delete(i));
    box.addEventListener("change", () => { editing.delete(i); moveAxis(i, box.value, true); });
  });
  document.querySelectorAll(".jog").forEach(holdToRun);
  buildInputs();
  $("no-cam").hidden = l.camera; $("cam").hidden = !l.camera;
  if (l.camera) refreshCamera();
}

let moveTimer = null, movePending = null;
function moveAxis(axis, value, now) {  // at most one move per repeat period while dragging
  movePending = { type: "move", axis, value: Number(value) };
  if (now) { clearTimeout(moveTimer); moveTimer = null; send(movePending); movePending = null; return; }
  if (moveTimer) return;
  send(movePending); movePending = null;
  moveTimer = setTimeout(() => { moveTimer = null; if (movePending) { send(movePending); movePending = null; } }, REPEAT_MS);
}

function jogSpeed() { return Number($("jog-speed").value) / 100; }

function startJog(axis, dir, source) {
  if (jogHeld && jogHeld.axis === axis && jogHeld.dir === dir) return;
  jogHeld = { axis, dir, source };
  const msg = () => ({ type: "jog", axis, dir, speed: jogSpeed() });
  send(msg());
  clearInterval(jogTimer);
  jogTimer = setInterval(() => send(msg()), REPEAT_MS);  // still held: keep the arm moving
  document.querySelectorAll(".jog").forEach((b) => b.classList.toggle("held",
    Number(b.dataset.axis) === axis && Number(b.dataset.dir) === dir));
}

function stopJog() {
  if (!jogHeld) return;
  jogHeld = null;
  clearInterval(jogTimer); jogTimer = null;
  send({ type: "release" });
  document.querySelectorAll(".jog.held").forEach((b) => b.classList.remove("held"));
}

function holdToRun(button) {
  const axis = Number(button.dataset.axis), dir = Number(button.dataset.dir);
  button.addEventListener("pointerdown", (e) => { button.setPointerCapture(e.pointerId); startJog(axis, dir, "pointer"); });
  for (const ev of ["pointerup", "pointercancel", "lostpointercapture"]) button.addEventListener(ev, stopJog);
  button.addEventListener("keydown", (e) => { if ((e.key === " " || e.key === "Enter") && !e.repeat) startJog(axis, dir, "key"); });
  button.addEventListener("keyup", stopJog);
  button.addEventListener("blur", stopJog);
  button.addEventListener("contextmenu", (e) => e.preventDefault());
}
window.addEventListener("blur", stopJog);
document.addEventListener("visibilitychange", () => { if (document.hidden) stopJog(); });
window.addEventListener("pagehide", () => { stopJog(); });
$("jog-speed").addEventListener("input", () => { $("jog-speed-text").textContent = `${$("jog-speed").value} %`; });

// Gamepad: an enabling button (LB or RB) must be held; the stick with the largest deflection jogs its axis.
const PAD_AXES = [0, 1, 2, 3];  // left x -> J1, left y -> J2, right x -> J5, right y -> J3
const PAD_JOINT = [0, 1, 4, 2];
setInterval(() => {
  const pads = navigator.getGamepads ? [...navigator.getGamepads()].filter(Boolean) : [];
  const pad = pads[0];
  $("gamepad").textContent = pad ? `gamepad: ${pad.id}` : "";
  if (!pad) { if (jogHeld && jogHeld.source === "pad") stopJog(); return; }
  const enabled = (pad.buttons[4] && pad.buttons[4].pressed) || (pad.buttons[5] && pad.buttons[5].pressed);
  let best = null;
  if (enabled) {
    PAD_AXES.forEach((a, k) => { const v = pad.axes[a] || 0; if (Math.abs(v) > 0.5 && (!best || Math.abs(v) > Math.abs(best.v))) best = { joint: PAD_JOINT[k], v }; });
    if (pad.buttons[0] && pad.buttons[0].pressed) best = { joint: GRIPPER, v: 1 };
    if (pad.buttons[1] && pad.buttons[1].pressed) best = { joint: GRIPPER, v: -1 };
  }
  if (best) startJog(best.joint, best.v > 0 ? 1 : -1, "pad");
  else if (jogHeld && jogHeld.source === "pad") stopJog();
}, REPEAT_MS);

// ---------------------------------------------------------------- state
let lastSeq = 0;  // the newest state shown: a reply that arrives after a newer push is older than the page
function render(s) {
  if (s.seq !== undefined) {
    if (s.seq < lastSeq) return;
    lastSeq = s.seq;
  }
  last = s;
  const st = $("state");
  st.textContent = s.state; st.className = `state ${s.state}`;
  $("mode").textContent = s.mode; $("mode").className = `mode ${s.mode}`;
  $("reason").textContent = s.reason || "";
  const auto = !s.manual_input;
  $("auto-banner").hidden = s.mode !== "automatic";
  $("manual-banner").hidden = s.mode === "automatic";
  document.body.classList.toggle("automatic", auto);
  document.querySelectorAll(".manual").forEach((el) => { el.disabled = auto; });
  showValues($("r-joints"), s.joints);
  showValues($("r-gripper"), [s.gripper]);
  showValues($("r-tool"), s.tool_mm);
  showValues($("r-euler"), s.euler_deg);
  if (limits) {
    [...s.joints, s.gripper].forEach((v, i) => {
      if (editing.has(i)) return;
      $(`s${i}`).value = v; $(`n${i}`).value = v.toFixed(1);
    });
  }
  $("run").disabled = auto || !s.program;
  $("continue").hidden = !s.paused;
  renderInputs(s.inputs || [], s.waiting);
  $("program-info").textContent = s.program ? `${s.program}${s.program_runs ? `: ${s.program_runs} run(s) done` : ""}` : "no program loaded";
  drawOverlay(s);
  renderRemote(s);
  view3d.update(s);  // the same state as the readout, in the same frame
}

// ---------------------------------------------------------------- RoboDK driving the arm (runtime/pendant/remote.py)
let popupShown = null;
function renderRemote(s) {
  const remote = s.mode === "automatic" && (s.reason || "").startsWith("RoboDK connected");
  $("auto-banner").textContent = remote ? "RoboDK CONNECTED: automatic mode, RoboDK drives the arm; STOP ends it"
                                        : "AUTOMATIC MODE: manual input off until Stop";
  if (s.popup && s.popup.t !== popupShown && s.t - s.popup.t < 60) {  // RoboDK's POPUP: until closed
    popupShown = s.popup.t;
    $("popup-text").textContent = `${s.popup.from}: ${s.popup.text}`;
    $("popup").hidden = false;
  }
}
$("popup-close").addEventListener("click", () => { $("popup").hidden = true; });

// ---------------------------------------------------------------- inputs IN0..IN7
// A toggle per input; a program waiting for one shows "waiting for INn = v" as the reason, marks that
// toggle, and puts a "Set INn = v" button beside STOP (as WAIT 0 puts Continue there).
function buildInputs() {
  const box = $("inputs");
  for (let i = 0; i < 8; i++) {
    const b = document.createElement("button");
    b.dataset.testid = `input-${i}`; b.dataset.input = i;
    b.setAttribute("aria-pressed", "false");
    b.innerHTML = `IN${i}<small>0</small>`;
    b.addEventListener("click", () => setInput(i, b.getAttribute("aria-pressed") === "true" ? 0 : 1));
    box.appendChild(b);
  }
}
function setInput(input, value) { api("/api/input", { input, value }).then(render).catch(showError); }
function renderInputs(values, waiting) {
  const awaited = waiting && waiting.name ? waiting.input : -1;
  values.forEach((v, i) => {
    const b = document.querySelector(`#inputs [data-input="${i}"]`);
    if (!b) return;
    b.setAttribute("aria-pressed", v ? "true" : "false");
    b.querySelector("small").textContent = String(v);
    b.classList.toggle("awaited", i === awaited);
    b.title = i === awaited ? waiting.text : "";
  });
  const set = $("set-input");
  set.hidden = awaited < 0;
  if (awaited >= 0) { set.textContent = `Set ${waiting.name} = ${waiting.value}`; set.dataset.input = awaited; set.dataset.value = waiting.value; }
}
$("set-input").addEventListener("click", (e) => setInput(Number(e.target.dataset.input), Number(e.target.dataset.value)));

// ---------------------------------------------------------------- camera
function refreshCamera() {
  const img = $("cam");
  img.onload = img.onerror = () => setTimeout(refreshCamera, 120);
  img.src = `/api/camera.jpg?t=${Date.now()}`;
}

function drawOverlay(s) {
  if (!s.camera) return;  // the server's view already carries the boxes and the crosshair
  const c = $("overlay"), img = $("cam");
  const w = (s.camera && s.camera.width) || img.naturalWidth || 640, h = (s.camera && s.camera.height) || img.naturalHeight || 480;
  if (c.width !== w || c.height !== h) { c.width = w; c.height = h; }
  const g = c.getContext("2d");
  g.clearRect(0, 0, w, h);
  g.strokeStyle = "#ffffff"; g.lineWidth = 1.5;
  g.beginPath(); g.moveTo(w / 2 - 25, h / 2); g.lineTo(w / 2 + 25, h / 2); g.moveTo(w / 2, h / 2 - 25); g.lineTo(w / 2, h / 2 + 25); g.stroke();
  g.beginPath(); g.arc(w / 2, h / 2, 10, 0, 2 * Math.PI); g.stroke();
  const colours = { red: "#ff3030", green: "#20d040", blue: "#3080ff" };
  for (const box of (s.camera && s.camera.boxes) || []) {
    g.strokeStyle = colours[box.colour] || "#ffff00"; g.lineWidth = box.colour === s.track_colour ? 4 : 2;
    g.strokeRect(box.x, box.y, box.w, box.h);
    g.fillStyle = g.strokeStyle; g.font = "14px sans-serif"; g.fillText(box.colour, box.x + 2, box.y - 4);
  }
}

// ---------------------------------------------------------------- buttons
function stopNow() {
  stopJog();
  send({ type: "stop", reason: "Stop pressed" });
  api("/api/stop", { reason: "Stop pressed" }).catch(showError);  // a second path, in case the socket is stuck
}
$("stop").addEventListener("pointerdown", stopNow);
$("stop").addEventListener("click", (e) => { if (e.detail === 0) stopNow(); });  // keyboard activation
document.addEventListener("keydown", (e) => { if (e.key === "Escape") stopNow(); });

$("continue").addEventListener("click", () => api("/api/continue", {}).catch(showError));
$("track").addEventListener("click", () => api("/api/track", { colour: $("track-colour").value }).catch(showError));

const whole = (v) => (Math.round(v) || 0).toFixed(0); // whole degrees, never "-0"

async function refreshTargets(list) {
  if (!list) list = (await (await fetch("/api/targets")).json()).targets;
  view3d.targets(list);
  const ol = $("targets");
  ol.innerHTML = "";
  list.forEach((t, i) => {
    const li = document.createElement("li");
    li.dataset.name = t.name;
    li.innerHTML = `<span class="name"></span> <small>${t.joints.map(whole).join(" ")} | ${whole(t.gripper)}</small>
      <button class="manual" data-act="up" title="move up">↑</button><button class="manual" data-act="down" title="move down">↓</button>
      <button class="manual" data-act="rename">rename</button><button class="manual" data-act="delete" title="delete">✕</button>`;
    li.querySelector(".name").textContent = t.name;
    li.querySelectorAll(".manual").forEach((b) => { b.disabled = !!last && !last.manual_input; });
    li.querySelectorAll("button").forEach((b) => b.addEventListener("click", () => targetAction(b.dataset.act, t.name, i, list)));
    ol.appendChild(li);
  });
}

async function targetAction(act, name, i, list) {
  try {
    let res;
    if (act === "delete") res = await fetch(`/api/targets/${encodeURIComponent(name)}`, { method: "DELETE" }).then(check);
    else if (act === "rename") {
      const to = prompt(`New name for ${name}`, name);
      if (!to || to === name) return;
      res = await fetch(`/api/targets/${encodeURIComponent(name)}`, { method: "PATCH", headers: { "Content-Type": "application/json" }, body: JSON.stringify({ name: to }) }).then(check);
    } else {
      const order = list.map((t) => t.name), j = act === "up" ? i - 1 : i + 1;
      if (j < 0 || j >= order.length) return;
      [order[i], order[j]] = [order[j], order[i]];
      res = await api("/api/targets/order", { order });
    }
    refreshTargets(res.targets);
  } catch (e) { showError(e); }
}

async function check(r) { const d = await r.json().catch(() => ({})); if (!r.ok) throw new Error(d.error || `${r.status} ${r.statusText}`); return d; }

$("record").addEventListener("click", async () => {
  try { refreshTargets((await api("/api/targets", {})).targets); } catch (e) { showError(e); }
});
$("play").addEventListener("click", () => api("/api/targets/play", {}).catch(showError));
$("save").addEventListener("click", async () => {
  const out = $("save-result");
  try {
    const r = await api("/api/targets/save", { name: $("program-name").value });
    out.className = "result"; out.textContent = `saved ${r.rasm}\nassembled ${r.rbin} (${r.bytes} bytes, ${r.instructions} instructions): loaded`;
  } catch (e) { out.className = "result error"; out.textContent = e.message; showError(e); }
});

$("program-file").addEventListener("change", async () => {
  const file = $("program-file").files[0];
  if (!file) return;
  const out = $("program-info");
  try {
    const r = await api(`/api/program?name=${encodeURIComponent(file.name)}`, null, await file.arrayBuffer());
    out.className = "result"; out.textContent = `loaded ${r.name} (${r.instructions} instructions)`;
    askToRun(r.name);  // not `last.program`: the state that names it may not have been pushed yet
  } catch (e) { showError(`${file.name}: ${e.message}`); }
  $("program-file").value = "";  // choosing the same file again loads it again
});
$("run").addEventListener("click", () => askToRun());

function askToRun(name) {
  name = name || (last && last.program);
  if (!name) return;
  const loop = $("loop").checked;
  $("confirm-text").textContent = `Run ${name} ${loop ? "in a loop until stopped" : "once"}? ` +
    "The arm moves at the program's own speeds (automatic mode); manual input is disabled until it stops.";
  const dlg = $("confirm");
  dlg.onclose = () => { if (dlg.returnValue === "ok") api("/api/program/run", { loop }).catch(showError); };
  dlg.showModal();
}

connect();
refreshTargets().catch(showError);
