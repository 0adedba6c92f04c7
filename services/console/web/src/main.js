// The operator console page. Everything it shows comes from the console's WebSocket (bus
// messages as JSON); everything it does goes back over it as actions the console checks and
// publishes as bus messages. Stop (button or Space) works whatever else the page is doing: it is
// handled before anything else and falls back to a plain POST when the socket is down.
import * as THREE from "three";
import { OrbitControls } from "three/examples/jsm/controls/OrbitControls.js";
import { CSS2DRenderer, CSS2DObject } from "three/examples/jsm/renderers/CSS2DRenderer.js";
import { parseUrdf, buildRobot } from "./urdf.js";
import { planAt, residualRows, statusMessage } from "./plan.js";
import { drawConstraints, entryItems, poseMatrix, taskItems } from "./learned.js";

const $ = (id) => document.getElementById(id);
const token = new URLSearchParams(location.search).get("token");
const withToken = (p) => (token ? `${p}?token=${encodeURIComponent(token)}` : p);

// What the tests (and a curious operator in the dev tools) can read.
const hook = {
  frames: 0,
  messages: 0,
  plans: 0,
  robotLoaded: false,
  ghostVisible: false,
  ghostTime: 0,
  playing: false,
  lastReply: null,
  replies: [],
  stopsSent: 0,
  selectedPlan: null,
  wsOpen: false,
};
window.__console = hook;

// ---------------------------------------------------------------- connection
let ws = null;
let nextId = 1;
const pending = new Map();

function logEvent(text) {
  const el = $("log");
  const line = document.createElement("div");
  line.textContent = `${new Date().toISOString().slice(11, 23)} ${text}`;
  el.prepend(line);
  while (el.childElementCount > 200) el.lastChild.remove();
}

function send(action) {
  const id = nextId++;
  const msg = { id, ...action };
  return new Promise((resolve) => {
    if (ws && ws.readyState === WebSocket.OPEN) {
      pending.set(id, resolve);
      ws.send(JSON.stringify(msg));
    } else {
      fetch(withToken("/api/action"), {
        method: "POST",
        headers: { "Content-Type": "application/json" },
        body: JSON.stringify(action),
      })
        .then((r) => r.json())
        .then((r) => resolve({ ...r, id }))
        .catch((e) => resolve({ ok: false, error: `console unreachable: ${e}`, id }));
    }
  }).then((r) => {
    hook.lastReply = { action: action.action, ...r };
    hook.replies.push(hook.lastReply);
    const text = r.ok ? `${action.action}: sent (${r.request_id})` : `${action.action}: ${r.error}`;
    $("action-result").textContent = text;
    $("action-result").className = r.ok ? "state-ok" : "state-bad";
    logEvent(text);
    return r;
  });
}

function connect() {
  const proto = location.protocol === "https:" ? "wss" : "ws";
  ws = new WebSocket(`${proto}://${location.host}${withToken("/ws")}`);
  ws.onopen = () => {
    hook.wsOpen = true;
    $("conn").textContent = "connected";
    $("conn").className = "state-ok";
  };
  ws.onclose = () => {
    hook.wsOpen = false;
    $("conn").textContent = "disconnected: retrying";
    $("conn").className = "state-bad";
    for (const [, resolve] of pending) resolve({ ok: false, error: "connection lost" });
    pending.clear();
    setTimeout(connect, 1000);
  };
  ws.onmessage = (ev) => {
    const m = JSON.parse(ev.data);
    if (m.reply) {
      const r = pending.get(m.reply.id);
      pending.delete(m.reply.id);
      if (r) r(m.reply);
      return;
    }
    if (m.channel) {
      hook.messages++;
      onBus(m);
    }
  };
}

// ---------------------------------------------------------------- the stop, first of all
function stop() {
  hook.stopsSent++;
  send({ action: "stop" });
}
window.addEventListener(
  "keydown",
  (e) => {
    if (e.code === "Space" || e.key === " ") {
      e.preventDefault();
      e.stopPropagation();
      stop();
    } else if (e.key === "Enter" && (e.ctrlKey || e.metaKey)) {
      e.preventDefault();
      approve();
    }
  },
  { capture: true },
);
$("stop").addEventListener("click", stop);
$("pause").addEventListener("click", () => send({ action: "pause" }));
$("resume").addEventListener("click", () => send({ action: "resume" }));
$("clear-stop").addEventListener("click", () => send({ action: "clear_stop" }));
// Buttons must not keep the focus: Space on a focused button would click it as well.
for (const b of document.querySelectorAll("button")) b.addEventListener("mouseup", () => b.blur());

// ---------------------------------------------------------------- 3D view
const view = $("view");
// Software WebGL (no GPU) is common on operator laptops in VMs and in CI: no antialiasing, one
// pixel per CSS pixel, and a frame only when something changed.
const renderer = new THREE.WebGLRenderer({ antialias: false, preserveDrawingBuffer: true });
renderer.setPixelRatio(1);
let dirty = true;
const redraw = () => {
  dirty = true;
};
view.prepend(renderer.domElement);
const labels = new CSS2DRenderer({ element: $("labels") });
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x262b31);
const camera = new THREE.PerspectiveCamera(50, 1, 0.01, 100);
camera.up.set(0, 0, 1);
const controls = new OrbitControls(camera, renderer.domElement);
controls.addEventListener("change", redraw);
controls.target.set(0.4, 0, 0.5);
scene.add(new THREE.HemisphereLight(0xffffff, 0x404040, 2.0));
const sun = new THREE.DirectionalLight(0xffffff, 1.5);
sun.position.set(2, -1, 4);
scene.add(sun);
const grid = new THREE.GridHelper(4, 40, 0x56606b, 0x3a4149);
grid.rotation.x = Math.PI / 2;
scene.add(grid);
scene.add(new THREE.AxesHelper(0.3));

const VIEWS = {
  front: [3, 0, 1],
  side: [0, -3, 1],
  top: [0.01, 0, 4],
  iso: [2.2, -2.2, 1.8],
};
function setView(name) {
  const [x, y, z] = VIEWS[name];
  camera.position.set(controls.target.x + x, controls.target.y + y, controls.target.z + z - 0.5);
  controls.update();
}
for (const b of document.querySelectorAll("#views button")) {
  b.addEventListener("click", () => setView(b.dataset.view));
}
setView("iso");

function resize() {
  const w = view.clientWidth;
  const h = view.clientHeight;
  renderer.setSize(w, h, false);
  labels.setSize(w, h);
  camera.aspect = w / Math.max(h, 1);
  camera.updateProjectionMatrix();
  redraw();
}
window.addEventListener("resize", resize);
resize();

function label(text) {
  const d = document.createElement("div");
  d.className = "label";
  d.textContent = text;
  return new CSS2DObject(d);
}

// ---------------------------------------------------------------- robot and ghost
let robotInfo = null;
let robot = null;
let ghost = null;
const eePaths = new THREE.Group();
scene.add(eePaths);

async function loadRobot() {
  const r = await fetch(withToken("/api/robot"));
  robotInfo = await r.json();
  $("robot-name").textContent = robotInfo.name;
  const urdf = parseUrdf(robotInfo.urdf);
  robot = buildRobot(urdf, { floatingJoint: robotInfo.floating_joint });
  ghost = buildRobot(urdf, {
    floatingJoint: robotInfo.floating_joint,
    ghost: true,
  });
  ghost.root.visible = false;
  scene.add(robot.root);
  scene.add(ghost.root);
  const sel = $("nudge-effector");
  for (const e of robotInfo.end_effectors) {
    const o = document.createElement("option");
    o.value = e.name;
    o.textContent = e.name;
    sel.append(o);
  }
  // where the drawn robot has a link (world frame), for the tests
  hook.framePosition = (name) => {
    const p = robot.framePosition(name);
    return p ? p.toArray() : null;
  };
  hook.robotLoaded = true;
  hook.links = urdf.links.size;
  hook.joints = urdf.joints.length;
  hook.linkStats = robot.stats;
}

// The first state frames the robot (a humanoid is taller than the default view; the named
// views keep this target).
let fitted = false;
function fitView() {
  const box = new THREE.Box3().setFromObject(robot.root);
  if (box.isEmpty()) return;
  const c = box.getCenter(new THREE.Vector3());
  const size = box.getSize(new THREE.Vector3()).length();
  controls.target.copy(c);
  const dir = new THREE.Vector3(1, -1, 0.8).normalize();
  camera.position.copy(c).addScaledVector(dir, Math.max(1.5, size * 1.4));
  controls.update();
  fitted = true;
}

let lastQ = "";
function onRobotState(m) {
  if (!robot) return;
  const key = JSON.stringify([m.joint_position, m.pose]);
  if (key === lastQ) return;
  lastQ = key;
  redraw();
  robot.setState(m.joint_name, m.joint_position, m.pose);
  if (!fitted) fitView();
  placeHandle();
  hook.robotState = { names: m.joint_name, q: m.joint_position };
}

// ---------------------------------------------------------------- plans
const plans = new Map();
let selected = null;
let playback = { t: 0, playing: false, last: 0 };

function selectPlan(p) {
  selected = p;
  hook.selectedPlan = p.msg.plan_id;
  const m = p.msg;
  const dur = m.t.length ? m.t[m.t.length - 1] : 0;
  $("plan-id").textContent = m.plan_id;
  $("plan-request").textContent = m.request_id;
  $("plan-status").textContent = p.status_name;
  $("plan-status").className = m.status === 0 ? "state-ok" : "state-bad";
  $("plan-duration").textContent = `${dur.toFixed(2)} s, ${m.num_knots} knots, solved in ${(m.solve_time_us / 1e3).toFixed(0)} ms`;
  $("plan-max").textContent = `${m.max_position_m.toExponential(2)} m, ${m.max_rotation_rad.toExponential(2)} rad`;
  $("plan-message").textContent = statusMessage(p);
  $("plan-digest").textContent = p.digest;
  const body = $("plan-residuals");
  body.replaceChildren();
  for (const r of residualRows(p.report)) {
    const tr = document.createElement("tr");
    if (!r.satisfied) tr.className = "violated";
    for (const v of [r.constraint, r.effector, r.target, r.position_m.toExponential(1), r.rotation_rad.toExponential(1)]) {
      const td = document.createElement("td");
      td.textContent = v;
      tr.append(td);
    }
    body.append(tr);
  }
  $("override").checked = false;
  updateApproveButtons();
  playback = { t: 0, playing: true, last: performance.now() };
  if (ghost) {
    ghost.root.visible = true;
    drawPaths(p);
  }
  redraw();
}

function updateApproveButtons() {
  const solved = selected && selected.msg.status === 0;
  $("approve").disabled = !selected || (!solved && !$("override").checked);
  $("reject").disabled = !selected;
}
$("override").addEventListener("change", updateApproveButtons);

function drawPaths(p) {
  eePaths.clear();
  if (!robotInfo) return;
  const m = p.msg;
  const dur = m.t.length ? m.t[m.t.length - 1] : 0;
  const colors = [0xffb000, 0x3fb7ff, 0xff4fd8, 0x7dff6a];
  robotInfo.end_effectors.forEach((e, i) => {
    const pts = [];
    const n = Math.max(2, m.num_knots * 4);
    for (let k = 0; k <= n; k++) {
      ghost.setPlanPoint(m.joint_names, planAt(m, (dur * k) / n));
      const w = ghost.framePosition(e.frame);
      if (w) pts.push(w);
    }
    if (pts.length > 1) {
      const g = new THREE.BufferGeometry().setFromPoints(pts);
      eePaths.add(new THREE.Line(g, new THREE.LineBasicMaterial({ color: colors[i % colors.length] })));
    }
  });
  hook.pathPoints = eePaths.children.map((l) => l.geometry.attributes.position.count);
}

function onPlan(p) {
  plans.set(p.msg.plan_id, p);
  hook.plans = plans.size;
  logEvent(`plan ${p.msg.plan_id}: ${p.status_name}`);
  selectPlan(p);
}

function approve() {
  if (!selected || $("approve").disabled) {
    $("action-result").textContent = !selected
      ? "approve: no plan to approve"
      : "approve: the plan is not solved: tick the override to execute it anyway";
    $("action-result").className = "state-bad";
    return;
  }
  send({
    action: "approve",
    plan_id: selected.msg.plan_id,
    digest: selected.digest,
    override_unsolved: $("override").checked,
  });
}
$("approve").addEventListener("click", approve);
$("reject").addEventListener("click", () => selected && send({ action: "reject", plan_id: selected.msg.plan_id }));
$("play").addEventListener("click", () => {
  playback.playing = !playback.playing;
  playback.last = performance.now();
});
$("scrub").addEventListener("input", () => {
  if (!selected) return;
  const m = selected.msg;
  const dur = m.t.length ? m.t[m.t.length - 1] : 0;
  playback.playing = false;
  playback.t = (dur * Number($("scrub").value)) / 1000;
});

function stepPlayback(now) {
  if (!selected || !ghost) return;
  if (playback.playing || hook.ghostTime !== Math.min(playback.t, selected.msg.t.at(-1) ?? 0)) redraw();
  const m = selected.msg;
  const dur = m.t.length ? m.t[m.t.length - 1] : 0;
  if (playback.playing) {
    playback.t += ((now - playback.last) / 1000) * Number($("speed").value);
    if (playback.t > dur + 0.5) playback.t = 0; // loop, with a short rest on the last knot
    $("scrub").value = String(Math.round((1000 * Math.min(playback.t, dur)) / Math.max(dur, 1e-9)));
  }
  playback.last = now;
  const t = Math.min(playback.t, dur);
  ghost.setPlanPoint(m.joint_names, planAt(m, t));
  $("plan-time").textContent = `${t.toFixed(2)} s`;
  $("play").textContent = playback.playing ? "Pause" : "Play";
  hook.ghostVisible = ghost.root.visible;
  hook.ghostTime = t;
  hook.playing = playback.playing;
}

// ---------------------------------------------------------------- executor, task, status
const EXEC = ["idle", "executing", "paused", "stopped", "done", "failed", "refused"];
const PHASES = ["waiting for poses", "planning", "preview", "executing", "gripper", "check", "reached", "failed", "nudge", "skipped"];
const TASK = ["idle", "running", "waiting for the operator", "finished", "aborted"];
const HB = ["starting", "ok", "degraded", "stopping"];
const heartbeats = new Map();

const refusals = [];
hook.refusals = refusals;
function onExecStatus(m) {
  if (m.state === 6 && !refusals.some((r) => r.utime === m.utime && r.plan_id === m.plan_id)) {
    refusals.push({ utime: m.utime, plan_id: m.plan_id, detail: m.detail });
    while (refusals.length > 5) refusals.shift();
    $("exec-refusals").textContent = refusals.map((r) => `${r.plan_id || "?"}: ${r.detail}`).join("; ");
    $("exec-refusals").className = "state-bad";
    logEvent(`executor refused ${m.plan_id}: ${m.detail}`);
  }
  const s = EXEC[m.state] ?? "?";
  $("exec-state").textContent = s;
  $("exec-state").className = m.state === 3 || m.state >= 5 ? "state-bad" : "state-ok";
  $("exec-state-bar").textContent = `executor: ${s}`;
  $("exec-plan").textContent = m.plan_id;
  $("exec-progress").textContent = `${(100 * m.progress).toFixed(0)} % (knot ${m.knot})`;
  $("exec-tracking").textContent = `${m.tracking_error.toFixed(4)} m (max ${m.max_tracking_error.toFixed(4)})`;
  $("exec-detail").textContent = m.detail;
  hook.exec = { state: s, plan_id: m.plan_id, progress: m.progress };
}

// The task panel: the learned task's steps (named from the model the KB serves), the current one
// highlighted, the sequencer's phase and prompts.
const taskModels = new Map(); // task name -> model (C-LEARN)
const fetchedTasks = new Set();
let taskStatus = null;
let taskStep = null;
let lastOutcome = null;
hook.task = null;

function stepLabel(st) {
  const parts = st.effectors.map((e) => {
      if (e.hold) return `${e.role}: holds where it is, ${e.gripper}`;
      const src = e.source.kind === "kb" ? `${e.source.entry}#${e.source.keyframe}` : e.source.kind;
      const f = e.goal.frame;
      const on = f.kind === "object" ? f.name : f.kind === "previous_keyframe" ? `prev ${f.role}` : f.kind;
      return `${e.role}: ${src} on ${on}, ${e.gripper}${e.move_in_line ? ", in line" : ""}`;
    });
  return parts.length ? parts.join("; ") : "no effector";
}

function onTaskModel(m) {
  let model;
  try {
    model = JSON.parse(m.model_json);
  } catch (e) {
    logEvent(`task model ${m.name}: not JSON (${e})`);
    return;
  }
  if (model.family !== "clearn" || !Array.isArray(model.steps)) return;
  taskModels.set(m.name, model);
  renderTask();
}

const WAITING = 2;
function renderTask() {
  const m = taskStatus;
  if (!m) return;
  const model = taskModels.get(m.task);
  if (!model && m.task && !fetchedTasks.has(m.task)) {
    fetchedTasks.add(m.task);
    send({ action: "fetch_task", name: m.task });
  }
  $("task-name").textContent = `${m.task} (${m.robot})`;
  $("task-state").textContent = `${TASK[m.state] ?? "?"}; ${m.interventions} interventions, ${m.nudges} nudges, ${m.retries} retries, ${m.skips} skips`;
  $("task-state").className = m.state === WAITING ? "state-warn" : m.state === 4 ? "state-bad" : "state-ok";
  // (a sequencer started again after a run is idle at step 0: nothing is current)
  const current = m.state === 0 ? -1 : taskStep && taskStep.task === m.task ? taskStep.step : m.step;
  if (m.state === 3 || m.state === 4) lastOutcome = { task: m.task, state: TASK[m.state], interventions: m.interventions, detail: m.detail };
  const labels = [];
  for (let i = 0; i < m.num_steps; i++) labels.push(model && model.steps[i] ? stepLabel(model.steps[i]) : `step ${i + 1}`);
  const ol = $("task-steps");
  if (ol.childElementCount !== m.num_steps || [...ol.children].some((li, i) => li.dataset.label !== labels[i])) {
    ol.replaceChildren();
    for (const l of labels) {
      const li = document.createElement("li");
      li.textContent = l;
      li.dataset.label = l;
      ol.append(li);
    }
  }
  [...ol.children].forEach((li, i) => {
    li.classList.toggle("current", i === current && m.state !== 3);
    li.classList.toggle("done", i < current || m.state === 3);
  });
  // The sequencer's prompt: what it waits for.
  let prompt = "";
  if (m.state === 0 && lastOutcome && lastOutcome.task === m.task) {
    prompt = `last run ${lastOutcome.state} (${lastOutcome.interventions} interventions); press Continue to run it again`;
  } else if (m.state === 0) prompt = "press Continue to start the task";
  else if (m.state === WAITING) prompt = `step ${current + 1} failed: ${m.detail || taskStep?.detail || "?"}; Retry, Skip, Abort or nudge`;
  else if (taskStep && taskStep.phase === 2) prompt = `preview plan ${taskStep.plan_id}: Approve (Ctrl+Enter) or Reject`;
  else if (m.state === 3) prompt = "task finished";
  else if (m.state === 4) prompt = `task aborted: ${m.detail}`;
  $("task-prompt").textContent = prompt;
  hook.task = {
    name: m.task,
    state: TASK[m.state] ?? "?",
    step: current,
    num_steps: m.num_steps,
    phase: taskStep ? PHASES[taskStep.phase] : null,
    plan_id: taskStep ? taskStep.plan_id : null,
    steps: labels,
    modelLoaded: !!model,
    prompt,
    nudges: m.nudges,
    lastOutcome: lastOutcome ? lastOutcome.state : null,
  };
}

function onTaskStatus(m) {
  taskStatus = m;
  if (m.detail) $("task-detail").textContent = m.detail;
  renderTask();
}

// A nudge's plan is previewed after NUDGE, PLANNING: the preview says whose nudge it is.
let nudgeText = "";
function onTaskStep(m) {
  taskStep = m;
  const phase = PHASES[m.phase] ?? "?";
  if (m.phase === 8) nudgeText = ` of ${m.nudge_effector} by [${m.nudge.map((x) => x.toFixed(3)).join(", ")}] m`;
  else if (m.phase !== 1 && m.phase !== 2) nudgeText = "";
  const nudge = m.phase === 8 ? nudgeText : m.phase === 2 && nudgeText ? ` (the nudge${nudgeText})` : "";
  $("task-phase").textContent = `step ${m.step + 1}/${m.num_steps}: ${phase}${nudge} (attempt ${m.attempts})`;
  $("plan-step").textContent = `${m.task} step ${m.step + 1}/${m.num_steps}, ${phase}${nudge}`;
  if (m.detail) $("task-detail").textContent = m.detail;
  renderTask();
}

function onRates(m) {
  const body = $("rates");
  body.replaceChildren();
  for (const c of m.channels) {
    const tr = document.createElement("tr");
    for (const v of [c.channel, c.hz.toFixed(1), (c.bytes_per_s / 1e3).toFixed(1), c.total]) {
      const td = document.createElement("td");
      td.textContent = v;
      tr.append(td);
    }
    body.append(tr);
  }
  hook.rates = Object.fromEntries(m.channels.map((c) => [c.channel, c.hz]));
}

function renderServices() {
  const now = performance.now();
  const body = $("services");
  body.replaceChildren();
  for (const [name, { m, at }] of [...heartbeats].sort()) {
    const tr = document.createElement("tr");
    const age = (now - at) / 1000;
    const cells = [name, HB[m.state] ?? "?", `${age.toFixed(0)} s`, m.messages_in, m.messages_out, m.detail];
    cells.forEach((v, i) => {
      const td = document.createElement("td");
      td.textContent = v;
      if (i === 1) td.className = age > 3 ? "state-bad" : m.state === 1 ? "state-ok" : "state-warn";
      tr.append(td);
    });
    body.append(tr);
  }
  hook.services = [...heartbeats.keys()].sort();
}
setInterval(renderServices, 500);

// ---------------------------------------------------------------- objects
const objects = new Map(); // key -> { mesh, label, seen }
function objectMarker(key, color, wire) {
  let o = objects.get(key);
  if (!o) {
    const mesh = new THREE.Mesh(
      new THREE.BoxGeometry(0.06, 0.06, 0.06),
      new THREE.MeshStandardMaterial({ color, wireframe: wire, transparent: true, opacity: wire ? 0.9 : 0.7 }),
    );
    const l = label(key);
    l.position.set(0, 0, 0.07);
    mesh.add(l);
    scene.add(mesh);
    o = { mesh, label: l };
    objects.set(key, o);
  }
  return o;
}
function place(mesh, p, q) {
  redraw();
  mesh.position.set(p[0], p[1], p[2]);
  if (q && q.length === 4 && Math.hypot(...q) > 0.5) mesh.quaternion.set(q[1], q[2], q[3], q[0]);
}
let perceived = [];
function onObjectPoses(m) {
  perceived = m.objects.map((o) => ({ ...o, rx: m.utime }));
  fillObjects();
  const body = $("objects");
  body.replaceChildren();
  for (const o of m.objects) {
    const mk = objectMarker(`seen:${o.name}`, 0xff9f1c, false);
    place(mk.mesh, o.position, o.orientation);
    const age = Math.max(0, (m.utime - o.last_seen_utime) / 1e6);
    mk.label.element.textContent = `${o.name} tags ${o.tag_ids.join(",")} ${age.toFixed(1)} s${o.stale ? " STALE" : ""}`;
    const tr = document.createElement("tr");
    for (const v of [o.name, o.tag_ids.join(","), `${age.toFixed(1)} s`, o.position.map((x) => x.toFixed(3)).join(" ")]) {
      const td = document.createElement("td");
      td.textContent = v;
      tr.append(td);
    }
    if (o.stale) tr.className = "violated";
    body.append(tr);
  }
}
function onSimScene(m) {
  for (const o of m.objects) {
    const mk = objectMarker(`sim:${o.name}`, 0x9ad1ff, true);
    place(mk.mesh, o.position, o.orientation);
    mk.label.element.textContent = `${o.name} (sim${o.held_by ? `, held by ${o.held_by}` : ""})`;
  }
  $("sim-scene").textContent = `${m.scene} / ${m.task}`;
  const checks = m.checks.map((c) => `${c.ok ? "ok" : "no"} ${c.name}`).join(", ");
  $("sim-checks").textContent = `${m.success ? "SUCCESS" : "not yet"}${checks ? `: ${checks}` : ""}`;
  hook.simObjects = m.objects.length;
}

// ---------------------------------------------------------------- camera image and tags
let lastTags = null;
function onCamera(m) {
  const { width: w, height: h } = m.msg;
  if (m.format === "unsupported" || w <= 0 || h <= 0) {
    $("camera-info").textContent = `camera: pixel format not shown`;
    return;
  }
  const cv = $("camera");
  const g = cv.getContext("2d");
  const draw = (src) => {
    cv.height = Math.round((cv.width * h) / w);
    g.drawImage(src, 0, 0, cv.width, cv.height);
    drawTags(g, cv.width / w);
    hook.cameraFrames = (hook.cameraFrames ?? 0) + 1;
    $("camera-info").textContent = `${w} x ${h} ${m.format}, ${lastTags ? lastTags.ndetections : 0} tags`;
  };
  const bin = atob(m.data_b64);
  if (m.format === "mjpeg") {
    const img = new Image();
    img.onload = () => draw(img);
    img.src = `data:image/jpeg;base64,${m.data_b64}`;
    return;
  }
  const bytes = Uint8Array.from(bin, (c) => c.charCodeAt(0));
  const px = new ImageData(w, h);
  const out = new Uint32Array(px.data.buffer); // little-endian: 0xAABBGGRR
  const stride = m.msg.row_stride;
  const ch = { gray: 1, rgb: 3, bgr: 3, rgba: 4, bgra: 4 }[m.format];
  const [ri, bi] = m.format.startsWith("bgr") ? [2, 0] : [0, 2];
  for (let y = 0; y < h; y++) {
    let i = y * stride;
    let o = y * w;
    if (ch === 1) {
      for (let x = 0; x < w; x++, i++, o++) {
        const v = bytes[i];
        out[o] = 0xff000000 | (v << 16) | (v << 8) | v;
      }
    } else {
      for (let x = 0; x < w; x++, i += ch, o++) {
        out[o] = 0xff000000 | (bytes[i + bi] << 16) | (bytes[i + 1] << 8) | bytes[i + ri];
      }
    }
  }
  const off = new OffscreenCanvas(w, h);
  off.getContext("2d").putImageData(px, 0, 0);
  draw(off);
}
function drawTags(g, scale) {
  if (!lastTags) return;
  g.lineWidth = 2;
  g.font = "12px monospace";
  for (const d of lastTags.detections) {
    g.strokeStyle = d.low_margin ? "#e3b341" : "#56d364";
    g.beginPath();
    d.corners.forEach(([x, y], k) => (k ? g.lineTo(x * scale, y * scale) : g.moveTo(x * scale, y * scale)));
    g.closePath();
    g.stroke();
    g.fillStyle = "#ff7b72";
    g.fillText(String(d.id), d.center[0] * scale + 4, d.center[1] * scale - 4);
  }
  hook.tagsDrawn = lastTags.detections.length;
}

// ---------------------------------------------------------------- nudges
// In teach mode a nudge is a teach move: the console plans it from the measured state (no
// sequencer needed), and its plan is previewed and approved like any other.
function nudgeOrTeach(n) {
  if ($("teach-mode").checked) return send({ action: "teach_move", ...n, shared: $("teach-shared").checked });
  return send({ action: "nudge", ...n });
}
const AXES = [["+x", [1, 0, 0]], ["-x", [-1, 0, 0]], ["+y", [0, 1, 0]], ["-y", [0, -1, 0]], ["+z", [0, 0, 1]], ["-z", [0, 0, -1]]];
for (const [name, d] of AXES) {
  const b = document.createElement("button");
  b.textContent = name;
  b.dataset.nudge = name;
  b.addEventListener("click", () => {
    const s = Number($("nudge-step").value);
    nudgeOrTeach({ effector: $("nudge-effector").value, displacement: d.map((x) => x * s), frame: $("nudge-frame").value });
  });
  b.addEventListener("mouseup", () => b.blur());
  $("nudge-buttons").append(b);
}
// Rotations about the tool point: roll / pitch / yaw = about x / y / z of the chosen frame.
const TURNS = [["+roll", [1, 0, 0]], ["-roll", [-1, 0, 0]], ["+pitch", [0, 1, 0]], ["-pitch", [0, -1, 0]], ["+yaw", [0, 0, 1]], ["-yaw", [0, 0, -1]]];
for (const [name, w] of TURNS) {
  const b = document.createElement("button");
  b.textContent = name;
  b.dataset.nudge = name;
  b.addEventListener("click", () => {
    const a = Number($("nudge-angle").value);
    nudgeOrTeach({ effector: $("nudge-effector").value, displacement: [0, 0, 0], rotation: w.map((x) => x * a), frame: $("nudge-frame").value });
  });
  b.addEventListener("mouseup", () => b.blur());
  $("nudge-rotations").append(b);
}
for (const b of document.querySelectorAll("[data-seq]")) {
  b.addEventListener("click", () => send({ action: "sequencer", command: b.dataset.seq }));
}
// Continue: resume a paused motion, else start the task (a sequencer waiting for START).
$("task-continue").addEventListener("click", () =>
  hook.exec && hook.exec.state === "paused" ? send({ action: "resume" }) : send({ action: "sequencer", command: "start" }),
);
$("task-pause").addEventListener("click", () => send({ action: "pause" }));

// ---------------------------------------------------------------- drag handle
// A sphere on the chosen end effector: drag it (in the plane facing the camera) and let go, and
// the hand is nudged by the drag (base frame, at most 10 cm: a longer drag is refused here).
// Three rings around it, about the base frame's x (red), y (green) and z (blue): drag one around
// and let go, and the hand is turned about its tool point by the angle swept about that axis
// (at most 0.5 rad, the sequencer's bound: more is refused here).
const handle = new THREE.Mesh(
  new THREE.SphereGeometry(0.03, 16, 12),
  new THREE.MeshBasicMaterial({ color: 0xffd33d, transparent: true, opacity: 0.8, depthTest: false }),
);
handle.renderOrder = 10;
handle.visible = false;
scene.add(handle);
const RING_RADIUS = 0.09;
const MAX_RING_RAD = 0.5;
// per axis: the unit axis and the ring's in-plane basis (u x v = axis), base frame
const RING_AXES = {
  x: [new THREE.Vector3(1, 0, 0), new THREE.Vector3(0, 1, 0), new THREE.Vector3(0, 0, 1), 0xff5555],
  y: [new THREE.Vector3(0, 1, 0), new THREE.Vector3(0, 0, 1), new THREE.Vector3(1, 0, 0), 0x55dd55],
  z: [new THREE.Vector3(0, 0, 1), new THREE.Vector3(1, 0, 0), new THREE.Vector3(0, 1, 0), 0x5599ff],
};
const rings = new THREE.Group();
rings.visible = false;
for (const [name, [axis, , , color]] of Object.entries(RING_AXES)) {
  const ring = new THREE.Mesh(
    new THREE.TorusGeometry(RING_RADIUS, 0.006, 8, 64),
    new THREE.MeshBasicMaterial({ color, transparent: true, opacity: 0.85, depthTest: false }),
  );
  // a torus lies in its xy plane: turn its z onto the axis
  ring.quaternion.setFromUnitVectors(new THREE.Vector3(0, 0, 1), axis);
  ring.renderOrder = 10;
  ring.userData.axis = name;
  rings.add(ring);
}
scene.add(rings);
const raycaster = new THREE.Raycaster();
let drag = null; // { start, plane }
let turn = null; // { axis, world, center, plane, v0, angle }
function effectorFrame() {
  const e = robotInfo && robotInfo.end_effectors.find((x) => x.name === $("nudge-effector").value);
  return e ? e.frame : null;
}
function placeHandle() {
  if (drag || turn || !robot || !$("nudge-drag").checked) {
    if (!$("nudge-drag").checked) {
      handle.visible = false;
      rings.visible = false;
    }
    return;
  }
  const f = effectorFrame();
  const p = f && robot.framePosition(f);
  handle.visible = !!p;
  rings.visible = !!p;
  if (p) {
    handle.position.copy(p);
    rings.position.copy(p);
    rings.quaternion.copy(robot.baseQuaternion());
  }
  redraw();
}
$("nudge-drag").addEventListener("change", placeHandle);
$("nudge-effector").addEventListener("change", placeHandle);
function pointerRay(ev) {
  const r = renderer.domElement.getBoundingClientRect();
  const ndc = new THREE.Vector2(((ev.clientX - r.left) / r.width) * 2 - 1, -((ev.clientY - r.top) / r.height) * 2 + 1);
  raycaster.setFromCamera(ndc, camera);
  return raycaster.ray;
}
renderer.domElement.addEventListener("pointerdown", (ev) => {
  if (!handle.visible) return;
  const ray = pointerRay(ev);
  if (!raycaster.intersectObject(handle).length) {
    const hit = raycaster.intersectObjects(rings.children)[0];
    if (!hit) return;
    const name = hit.object.userData.axis;
    const world = RING_AXES[name][0].clone().applyQuaternion(robot.baseQuaternion());
    const center = rings.position.clone();
    const plane = new THREE.Plane().setFromNormalAndCoplanarPoint(world, center);
    const p = ray.intersectPlane(plane, new THREE.Vector3());
    if (!p) return;
    turn = { axis: name, world, center, plane, v0: p.sub(center), angle: 0, base: rings.quaternion.clone() };
    controls.enabled = false;
    renderer.domElement.setPointerCapture(ev.pointerId);
    ev.stopImmediatePropagation();
    return;
  }
  const normal = camera.getWorldDirection(new THREE.Vector3());
  drag = { start: handle.position.clone(), plane: new THREE.Plane().setFromNormalAndCoplanarPoint(normal, handle.position) };
  controls.enabled = false;
  renderer.domElement.setPointerCapture(ev.pointerId);
  ev.stopImmediatePropagation(); // the orbit controls do not see this press
}, { capture: true });
renderer.domElement.addEventListener("pointermove", (ev) => {
  if (turn) {
    const p = pointerRay(ev).intersectPlane(turn.plane, new THREE.Vector3());
    if (!p) return;
    const v1 = p.sub(turn.center);
    turn.angle = Math.atan2(turn.world.dot(turn.v0.clone().cross(v1)), turn.v0.dot(v1));
    rings.quaternion.copy(new THREE.Quaternion().setFromAxisAngle(turn.world, turn.angle).multiply(turn.base));
    $("action-result").textContent = `turn about ${turn.axis}: ${((turn.angle * 180) / Math.PI).toFixed(1)} deg`;
    $("action-result").className = "";
    redraw();
    return;
  }
  if (!drag) return;
  const p = pointerRay(ev).intersectPlane(drag.plane, new THREE.Vector3());
  if (p) handle.position.copy(p);
  redraw();
});
renderer.domElement.addEventListener("pointerup", () => {
  if (turn) {
    const { axis, angle } = turn;
    turn = null;
    controls.enabled = true;
    const rotation = RING_AXES[axis][0].toArray().map((a) => a * angle);
    hook.lastTurn = { axis, angle, rotation };
    if (Math.abs(angle) > MAX_RING_RAD) {
      $("action-result").textContent = `turn of ${((angle * 180) / Math.PI).toFixed(1)} deg: at most ${((MAX_RING_RAD * 180) / Math.PI).toFixed(0)} deg per nudge`;
      $("action-result").className = "state-bad";
    } else if (Math.abs(angle) >= 0.0035) {
      nudgeOrTeach({ effector: $("nudge-effector").value, displacement: [0, 0, 0], rotation, frame: "base" });
    }
    placeHandle();
    return;
  }
  if (!drag) return;
  const world = handle.position.clone().sub(drag.start);
  drag = null;
  controls.enabled = true;
  // world -> base frame (a floating base may be turned)
  const d = world.clone().applyQuaternion(robot.baseQuaternion().invert());
  hook.lastDrag = { world: world.toArray(), base: d.toArray() };
  if (d.length() > 0.1) {
    $("action-result").textContent = `drag of ${(100 * d.length()).toFixed(1)} cm: at most 10 cm per nudge`;
    $("action-result").className = "state-bad";
  } else if (d.length() >= 0.001) {
    nudgeOrTeach({ effector: $("nudge-effector").value, displacement: d.toArray(), frame: "base" });
  }
  placeHandle();
});
hook.cameraDirection = () => camera.getWorldDirection(new THREE.Vector3()).toArray();
// where the point at angle `theta` (rad, from the ring's u towards its v) of ring `axis` is on the
// screen (CSS pixels), for the tests
hook.ringScreen = (axis, theta) => {
  if (!rings.visible) return null;
  const [, u, v] = RING_AXES[axis];
  const p = u.clone().multiplyScalar(Math.cos(theta)).addScaledVector(v, Math.sin(theta)).multiplyScalar(RING_RADIUS);
  p.applyQuaternion(rings.quaternion).add(rings.position).project(camera);
  const r = renderer.domElement.getBoundingClientRect();
  return [r.left + ((p.x + 1) / 2) * r.width, r.top + ((1 - p.y) / 2) * r.height];
};
// where the handle is on the screen (CSS pixels), for the tests
hook.handleScreen = () => {
  if (!handle.visible) return null;
  const v = handle.position.clone().project(camera);
  const r = renderer.domElement.getBoundingClientRect();
  return [r.left + ((v.x + 1) / 2) * r.width, r.top + ((1 - v.y) / 2) * r.height];
};


// ---------------------------------------------------------------- teach
// Keyframes live in the console (TEACH); the KB's answers come back by request id.
const kbWaiting = new Map(); // request id -> what the page does with the answer
const kbEarly = new Map(); // answers that came before the action's reply
hook.teach = { keyframes: 0, roles: [], sent: [], learned: [], tasks: [], grippers: {}, gripRequests: [], gripRefusals: [], gripCommands: [] };
// gripper requests the console sent (TEACH) -> {role, close}; their refusals come on ERROR_REPLY
const gripWaiting = new Map();
let teachRoles = null;
function teachResult(text, ok) {
  $("teach-result").textContent = text;
  $("teach-result").className = ok ? "state-ok" : "state-bad";
  logEvent(text);
}
function onTeach(m) {
  const roles = Object.keys(m.roles);
  if (!teachRoles) {
    teachRoles = roles;
    hook.teach.roles = roles;
    for (const r of roles) {
      for (const id of ["teach-effector", "teach-roles"]) {
        const o = document.createElement("option");
        o.value = r;
        o.textContent = r;
        $(id).append(o);
      }
      const l = document.createElement("label");
      l.textContent = `${r} gripper `;
      const sel = document.createElement("select");
      sel.id = `teach-gripper-${r}`;
      for (const g of ["open", "closed"]) {
        const o = document.createElement("option");
        o.value = g;
        o.textContent = g;
        sel.append(o);
      }
      l.append(sel);
      $("teach-grippers").append(l);
      const g = document.createElement("span");
      g.textContent = `${r}: `;
      for (const [what, close] of [["Open", false], ["Close", true]]) {
        const b = document.createElement("button");
        b.id = `teach-${what.toLowerCase()}-${r}`;
        b.textContent = what;
        b.addEventListener("click", () =>
          send({ action: "teach_gripper", effector: r, close }).then((x) => !x.ok && teachResult(`${r} ${what.toLowerCase()}: ${x.error}`, false)),
        );
        g.append(b);
      }
      const st = document.createElement("span");
      st.id = `teach-grip-state-${r}`;
      g.append(" ", st, " ");
      $("teach-grip-buttons").append(g);
    }
    if (roles.length > 1) {
      const o = document.createElement("option");
      o.value = roles.join(",");
      o.textContent = "all hands";
      $("teach-roles").append(o);
    }
  }
  const ol = $("teach-keyframes");
  ol.replaceChildren();
  for (const k of m.keyframes) {
    const li = document.createElement("li");
    li.textContent = Object.entries(k.effectors)
      .map(([r, e]) => `${r} ${e.gripper} (${e.pose.position.map((x) => x.toFixed(3)).join(" ")})`)
      .join("; ");
    ol.append(li);
  }
  $("teach-count").textContent = `${m.keyframes.length} keyframes`;
  hook.teach.keyframes = m.keyframes.length;
  hook.teach.grippers = m.grippers || {};
  for (const [r, g] of Object.entries(hook.teach.grippers)) {
    const el = $(`teach-grip-state-${r}`);
    if (el && !el.dataset.refused) el.textContent = g;
  }
  for (const q of m.grip_requests || []) {
    if (hook.teach.gripRequests.includes(q.request_id)) continue;
    hook.teach.gripRequests.push(q.request_id);
    gripWaiting.set(q.request_id, q);
    const el = $(`teach-grip-state-${q.role}`);
    if (el) {
      delete el.dataset.refused;
      el.className = "";
      el.textContent = `${q.close ? "closing" : "opening"}...`;
    }
    const early = kbEarly.get(q.request_id);
    if (early && early.error) {
      kbEarly.delete(q.request_id);
      onGripRefusal(early.error);
    }
  }
}
// The executor refused a gripper request of the console (stopped, paused, unknown effector).
function onGripRefusal(m) {
  const q = gripWaiting.get(m.request_id);
  if (!q) return false;
  gripWaiting.delete(m.request_id);
  const text = `${q.role} gripper ${q.close ? "close" : "open"} refused by the ${m.service}: ${m.message}`;
  hook.teach.gripRefusals.push(m.message);
  const el = $(`teach-grip-state-${q.role}`);
  if (el) {
    el.dataset.refused = "1";
    el.textContent = `${hook.teach.grippers[q.role] ?? "?"} (${q.close ? "close" : "open"} refused)`;
    el.className = "state-bad";
  }
  teachResult(text, false);
  return true;
}
// The executor forwarded a gripper command to the robot (the console's or the sequencer's).
function onGripCommand(m) {
  hook.teach.gripCommands.push({ effector: m.effector, close: m.close });
  for (const [id, q] of gripWaiting) {
    if (q.effector === m.effector && q.close === m.close) {
      gripWaiting.delete(id);
      const el = $(`teach-grip-state-${q.role}`);
      if (el) {
        delete el.dataset.refused;
        el.className = "state-ok";
        el.textContent = m.close ? "closed" : "open";
      }
      teachResult(`${q.role} gripper ${m.close ? "closed" : "opened"}: the executor sent it to the robot`, true);
      break;
    }
  }
}
function fillObjects() {
  const sel = $("teach-object");
  const names = perceived.map((o) => o.name);
  if ([...sel.options].map((o) => o.value).join() === names.join()) return;
  const was = sel.value;
  sel.replaceChildren();
  for (const n of names) {
    const o = document.createElement("option");
    o.value = n;
    o.textContent = n;
    sel.append(o);
  }
  if (names.includes(was)) sel.value = was;
  if (!$("teach-type").value) $("teach-type").value = sel.value;
}
$("teach-object").addEventListener("change", () => {
  $("teach-type").value = $("teach-object").value;
});
const num = (id) => Number($(id).value) || 0;
$("teach-move").addEventListener("click", () =>
  send({
    action: "teach_move",
    effector: $("teach-effector").value,
    displacement: [num("teach-dx"), num("teach-dy"), num("teach-dz")],
    rotation: [num("teach-rx"), num("teach-ry"), num("teach-rz")].map((d) => (d * Math.PI) / 180),
    frame: $("teach-frame").value,
    shared: $("teach-shared").checked,
  }),
);
$("teach-mark").addEventListener("click", () => {
  const grippers = {};
  for (const r of teachRoles || []) grippers[r] = $(`teach-gripper-${r}`).value;
  send({ action: "teach_mark", grippers }).then((r) => !r.ok && teachResult(`mark: ${r.error}`, false));
});
$("teach-undo").addEventListener("click", () => send({ action: "teach_undo" }));
$("teach-clear").addEventListener("click", () => send({ action: "teach_clear" }));

// Send an action whose answer comes from the KB: `then(reply)` gets KB_REPLY / KB_TASK_MODEL,
// errors show in the teach panel.
function kbAsk(action, what, then) {
  return send(action).then((r) => {
    if (!r.ok) {
      teachResult(`${what}: ${r.error}`, false);
      return;
    }
    const w = { what, then };
    const early = kbEarly.get(r.request_id);
    if (early) {
      kbEarly.delete(r.request_id);
      kbAnswer(w, early);
    } else kbWaiting.set(r.request_id, w);
  });
}
function kbAnswer(w, a) {
  if (a.error) teachResult(`${w.what}: ${a.error.message}`, false);
  else w.then(a.msg);
}
function onKbAnswer(m, isError) {
  const id = m.request_id;
  const a = isError ? { error: m } : { msg: m };
  const w = kbWaiting.get(id);
  if (w) {
    kbWaiting.delete(id);
    kbAnswer(w, a);
  } else if (id && id.startsWith("console-")) {
    kbEarly.set(id, a);
    while (kbEarly.size > 50) kbEarly.delete(kbEarly.keys().next().value);
  }
}

$("teach-send").addEventListener("click", () => {
  const id = $("teach-id").value.trim();
  const object = $("teach-object").value;
  const objects = {};
  for (const o of perceived) {
    objects[o.name] = {
      object_type: o.name === object ? $("teach-type").value.trim() || o.name : o.name,
      symmetry_axis: o.name === object && $("teach-sym").checked ? [0, 0, 1] : null,
    };
  }
  const demo = { id, objects };
  if ($("teach-kind").value === "entry") {
    demo.label = { object_type: $("teach-type").value.trim(), mode: $("teach-mode-name").value.trim(), object, roles: $("teach-roles").value.split(",") };
  } else {
    demo.task = $("teach-task").value.trim();
    demo.roles = $("teach-roles").value.split(",");
  }
  kbAsk({ action: "teach_send", demo }, "send demo", (reply) => {
    const stored = reply.keys[0];
    teachResult(`the KB stored demo ${stored}`, true);
    hook.teach.sent.push(stored);
    $("teach-learn-demo").value = stored;
    send({ action: "teach_clear" });
  });
});

// ---- previews of what was learned
const learned = new THREE.Group();
scene.add(learned);
function objectPose(name) {
  const o = perceived.find((x) => x.name === name);
  if (!o) return null;
  const [w, x, y, z] = o.orientation;
  return { position: o.position, orientation: { w, x, y, z } };
}
function showPreview(kind, key, object, items) {
  learned.clear();
  const pose = objectPose(object);
  if (!pose) {
    teachResult(`preview of ${key}: object ${object} not perceived`, false);
    return;
  }
  const drawn = drawConstraints(learned, poseMatrix(pose), items);
  // frame the object: the view turns to it from where the camera is, 0.7 m away
  const target = new THREE.Vector3(...pose.position);
  const dir = camera.position.clone().sub(controls.target).normalize();
  controls.target.copy(target);
  camera.position.copy(target).addScaledVector(dir, 0.7);
  controls.update();
  hook.preview = { kind, key, object, objectPose: pose, ...drawn };
  $("teach-preview-info").textContent = `${kind} ${key} on ${object}: ${drawn.boxes.length} TSR boxes, ${drawn.cones.length} axis cones, ${drawn.rings.length} rings, ${drawn.spheres.length} pose targets`;
  redraw();
}
function previewEntry(entry) {
  const object = perceived.some((o) => o.name === $("teach-object").value) ? $("teach-object").value : entry.object_type;
  showPreview("entry", `${entry.object_type}/${entry.mode}`, object, entryItems(entry));
}
$("teach-learn-entry").addEventListener("click", () => {
  const [object_type, mode] = [$("teach-type").value.trim(), $("teach-mode-name").value.trim()];
  kbAsk({ action: "kb_learn_entry", object_type, mode, seed: 1 }, "learn entry", (reply) => {
    const entry = JSON.parse(reply.items_json[0]);
    teachResult(`learned ${reply.keys[0]} from ${entry.demos} demos (${entry.keyframes.length} keyframes)`, true);
    hook.teach.learned.push(reply.keys[0]);
    previewEntry(entry);
  });
});
$("teach-preview-entry").addEventListener("click", () => {
  const [object_type, mode] = [$("teach-type").value.trim(), $("teach-mode-name").value.trim()];
  kbAsk({ action: "kb_query", kind: "entry", filter: object_type }, "preview entry", (reply) => {
    const entry = reply.items_json.map((j) => JSON.parse(j)).find((e) => e.mode === mode);
    if (!entry) teachResult(`the KB has no entry ${object_type}/${mode}`, false);
    else previewEntry(entry);
  });
});
$("teach-learn-task").addEventListener("click", () => {
  const demo_id = $("teach-learn-demo").value.trim();
  kbAsk({ action: "kb_learn_task", demo_id, task_name: $("teach-learn-name").value.trim() }, "learn task", (m) => {
    const model = JSON.parse(m.model_json);
    teachResult(`learned task ${m.name} (${model.steps.length} steps) from ${demo_id}`, true);
    hook.teach.tasks.push(m.name);
    addTaskName(m.name);
    $("task-list").value = m.name;
    previewTask(model);
  });
});
function previewTask(model) {
  // the object most steps are relative to
  const count = new Map();
  for (const st of model.steps) for (const e of st.effectors) if (e.goal.frame.kind === "object") count.set(e.goal.frame.name, (count.get(e.goal.frame.name) ?? 0) + 1);
  const object = [...count].sort((a, b) => b[1] - a[1])[0]?.[0];
  if (object) showPreview("task", model.name, object, taskItems(model, object));
}
$("teach-preview-clear").addEventListener("click", () => {
  learned.clear();
  hook.preview = null;
  $("teach-preview-info").textContent = "";
  redraw();
});

$("sim-reset").addEventListener("click", () =>
  send({ action: "sim_reset" }).then((r) => {
    if (r.ok) hook.simReset = r.request_id;
    logEvent(r.ok ? `scene reset asked (${r.request_id})` : `scene reset: ${r.error}`);
  }),
);

// ---- tasks from the KB: list, load, start
function addTaskName(name) {
  if ([...$("task-list").options].some((o) => o.value === name)) return;
  const o = document.createElement("option");
  o.value = name;
  o.textContent = name;
  $("task-list").append(o);
}
$("task-refresh").addEventListener("click", () =>
  kbAsk({ action: "kb_query", kind: "task" }, "list tasks", (reply) => {
    for (const k of reply.keys) addTaskName(k);
    hook.taskList = reply.keys;
  }),
);
$("task-load").addEventListener("click", () => {
  const name = $("task-list").value;
  if (name) kbAsk({ action: "fetch_task", name }, "load task", (m) => showLoaded(m.name));
});
function showLoaded(name) {
  const model = taskModels.get(name);
  if (!model) return;
  hook.loadedTask = { name, steps: model.steps.map(stepLabel) };
  if (!taskStatus || taskStatus.task !== name) {
    $("task-name").textContent = `${name} (loaded, not running)`;
    const ol = $("task-steps");
    ol.replaceChildren();
    for (const l of hook.loadedTask.steps) {
      const li = document.createElement("li");
      li.textContent = l;
      li.dataset.label = l;
      ol.append(li);
    }
  }
}
// Start: `apprentice up` starts the sequencer for the task; once it is idle for that task, the
// page sends its START.
let startWanted = null;
$("task-start").addEventListener("click", () => {
  const name = $("task-list").value;
  if (!name) return;
  send({ action: "start_task", name }).then((r) => {
    if (r.ok) {
      startWanted = { name, at: Date.now(), request_id: r.request_id };
      hook.startWanted = name;
    }
  });
});
function maybeStart(m) {
  if (startWanted && m.task === startWanted.name && m.state === 0) {
    startWanted = null;
    hook.startWanted = null;
    send({ action: "sequencer", command: "start" });
  }
}

// ---------------------------------------------------------------- dispatch
function onBus(m) {
  switch (m.channel) {
    case "EST_ROBOT_STATE": return onRobotState(m.msg);
    case "PLAN": return onPlan(m);
    case "EXEC_STATUS": return onExecStatus(m.msg);
    case "HEARTBEAT":
      heartbeats.set(m.msg.service, { m: m.msg, at: performance.now() });
      if (m.msg.service === "logger") {
        $("log-file").textContent = m.msg.detail;
        hook.logFile = m.msg.detail;
      }
      return undefined;
    case "CONSOLE_RATES": return onRates(m.msg);
    case "OBJECT_POSES": return onObjectPoses(m.msg);
    case "SIM_SCENE_STATE": return onSimScene(m.msg);
    case "SIM_CLOCK": $("sim-time").textContent = `${(m.msg.utime / 1e6).toFixed(2)} s (x${m.msg.speed})`; return undefined;
    case "TASK_STATUS": maybeStart(m.msg); return onTaskStatus(m.msg);
    case "TEACH": return onTeach(m.msg);
    case "KB_REPLY": return onKbAnswer(m.msg, false);
    case "TASK_STEP": return onTaskStep(m.msg);
    case "KB_TASK_MODEL": onTaskModel(m.msg); return onKbAnswer(m.msg, false);
    case "CAMERA_IMAGE": return onCamera(m);
    case "TAG_DETECTIONS": lastTags = m.msg; return undefined;
    case "ERROR_REPLY":
      logEvent(`error from ${m.msg.service}: ${m.msg.message}`);
      if (onGripRefusal(m.msg)) return undefined;
      return onKbAnswer(m.msg, true);
    case "GRIPPER_COMMAND": logEvent(`gripper ${m.msg.effector} ${m.msg.close ? "close" : "open"} sent to the robot`); return onGripCommand(m.msg);
    case "GRIPPER_REQUEST": logEvent(`gripper request ${m.msg.header.request_id}: ${m.msg.effector} ${m.msg.close ? "close" : "open"} from ${m.msg.header.sender}`); return undefined;
    case "PLAN_APPROVAL": logEvent(`${m.msg.approve ? "approval" : "rejection"} of ${m.msg.plan_id} by ${m.msg.operator_name}`); return undefined;
    case "PLAN_REQUEST": logEvent(`plan request ${m.msg.header.request_id} for ${m.msg.robot}`); return undefined;
    default: return undefined;
  }
}

let lastRender = -1e9;
function frame(now) {
  stepPlayback(now);
  controls.update();
  // at most 15 frames a second
  if (dirty && now - lastRender >= 66) {
    dirty = false;
    lastRender = now;
    renderer.render(scene, camera);
    labels.render(scene, camera);
    hook.frames++;
  }
  requestAnimationFrame(frame);
}

loadRobot()
  .catch((e) => {
    logEvent(`robot not loaded: ${e}`);
    console.error(`robot not loaded: ${e}`);
  })
  .finally(() => {
    connect();
    requestAnimationFrame(frame);
  });
