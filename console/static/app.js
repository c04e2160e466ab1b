// The darkpath console page: one WebSocket, a canvas map, lists beside it.
"use strict";

const S = {
  site: null, frame: null, trails: new Map(), alerts: [], metrics: {}, selected: null,
  role: "viewer", mapImg: null, heatImg: null, dirty: true, replay: null, ws: null, retry: 500,
  frames: 0, draws: 0,
};
const TRAIL_MAX = 1200;
const TRAIL_STEP_M = 0.1, TRAIL_STEP_S = 1.0;  // as console/view.py keeps them
const TRAIL_DRAWN = 200;  // the last points of a trail drawn live (a replay draws it whole)
const LIST_PERIOD_MS = 500;  // the track list is rewritten twice a second; the map every frame
const $ = (id) => document.getElementById(id);

function say(text, error) {
  const m = $("message");
  m.textContent = text;
  m.className = error ? "error" : "";
}

function fmt(v, nd = 2) { return v === null || v === undefined ? "-" : Number(v).toFixed(nd); }

async function start() {
  const r = await fetch("/api/site");
  if (!r.ok) { location.href = "/login"; return; }
  S.site = await r.json();
  S.role = S.site.role;
  $("site-name").textContent = "darkpath · " + S.site.site;
  $("who").textContent = S.site.user + " (" + S.site.role + ")";
  for (const b of $("role-buttons").querySelectorAll("button")) {
    b.disabled = S.role !== "operator";
    b.addEventListener("click", () => setRole(b.dataset.role));
  }
  S.mapImg = await loadImage("/api/map.png");
  $("heat").addEventListener("change", toggleHeat);
  for (const id of ["show-fov", "show-trails"]) $(id).addEventListener("change", () => { S.dirty = true; });
  $("map").addEventListener("click", clickMap);
  $("events-load").addEventListener("click", loadEvents);
  setupCameras();
  window.addEventListener("resize", () => { S.dirty = true; });
  connect();
  requestAnimationFrame(draw);
}

function loadImage(src) {
  return new Promise((ok, bad) => {
    const img = new Image();
    img.onload = () => ok(img);
    img.onerror = () => bad(new Error("cannot load " + src));
    img.src = src;
  });
}

async function toggleHeat() {
  if ($("heat").checked && !S.heatImg) {
    try { S.heatImg = await loadImage("/api/visibility.png"); }
    catch (e) { say("visibility heat map unavailable (is the scorer running?)", true); $("heat").checked = false; }
  }
  S.dirty = true;
}

function connect() {
  const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
  S.ws = ws;
  ws.onopen = () => { S.retry = 500; $("connection").textContent = "live"; $("connection").className = "good"; };
  ws.onclose = () => {
    $("connection").textContent = "reconnecting…"; $("connection").className = "bad";
    setTimeout(connect, S.retry); S.retry = Math.min(S.retry * 2, 8000);
  };
  ws.onmessage = (ev) => {
    const m = JSON.parse(ev.data);
    if (m.type === "snapshot") onSnapshot(m);
    else if (m.type === "frame") onFrame(m);
    else if (m.type === "alert") onAlert(m.alert);
    else if (m.type === "notice") addNotice(m.notice);
    else if (m.type === "ok") say(m.text, false);
    else if (m.type === "error") say(m.text, true);
    else if (m.type === "events") showEvents(m.events);
  };
}

function onSnapshot(m) {
  S.trails = new Map(Object.entries(m.trails).map(([k, v]) => [Number(k), v]));
  S.alerts = m.alerts;
  S.metrics = m.metrics || {};
  $("notices").textContent = "";
  for (const n of m.notices.slice().reverse()) addNotice(n);
  renderAlerts();
  onFrame(m);
}

function onFrame(m) {
  S.frame = m;
  S.frames++;
  const live = new Set();
  for (const t of m.tracks) {
    live.add(t.id);
    let tr = S.trails.get(t.id);
    if (!tr) { tr = []; S.trails.set(t.id, tr); }
    const last = tr[tr.length - 1];
    if (!last || (last[0] < m.t && (m.t - last[0] >= TRAIL_STEP_S || Math.hypot(t.x - last[1], t.y - last[2]) >= TRAIL_STEP_M))) {
      tr.push([m.t, t.x, t.y]);
      if (tr.length > TRAIL_MAX) tr.shift();
    }
  }
  for (const id of S.trails.keys()) if (!live.has(id)) S.trails.delete(id);
  $("clock").textContent = m.t === null ? "" : "t " + fmt(m.t, 1) + " s";
  const now = performance.now();
  if (m.type === "snapshot" || !S.listed || now - S.listed > LIST_PERIOD_MS) {
    S.listed = now;
    renderTracks(m.tracks);
    renderServices(m.services);
  }
  S.dirty = true;
}

const trackItems = new Map();
function renderTracks(tracks) {
  const ul = $("tracks");
  const seen = new Set();
  for (const t of tracks) {
    seen.add(t.id);
    let li = trackItems.get(t.id);
    if (!li) {
      li = document.createElement("li");
      li.addEventListener("click", () => select(t.id));
      trackItems.set(t.id, li);
      ul.appendChild(li);
    }
    const text = "#" + t.id + " " + t.role + " · covert " + fmt(t.score) + (t.coasting ? " · coasting" : "");
    if (li.textContent !== text) li.textContent = text;
    const cls = "role-" + t.role + (S.selected === t.id ? " selected" : "");
    if (li.className !== cls) li.className = cls;
    li.dataset.trackId = t.id; li.dataset.role = t.role; li.dataset.x = t.x; li.dataset.y = t.y;
  }
  for (const [id, li] of trackItems) if (!seen.has(id)) { li.remove(); trackItems.delete(id); }
  $("track-count").textContent = tracks.length;
  if (S.selected !== null) {
    const t = tracks.find((x) => x.id === S.selected);
    $("track-title").textContent = t ? "#" + t.id + " at (" + fmt(t.x, 1) + ", " + fmt(t.y, 1) + ") role " + t.role
      : "#" + S.selected + " is gone";
  }
}

function select(id) {
  S.selected = id;
  $("track-detail").hidden = false;
  S.dirty = true;
  if (S.frame) renderTracks(S.frame.tracks);
}

function setRole(role) {
  if (S.selected === null) { say("select a track first", true); return; }
  S.ws.send(JSON.stringify({ type: "set_role", track_id: S.selected, role }));
}

function onAlert(a) {
  S.alerts.unshift(a);
  if (S.alerts.length > 200) S.alerts.pop();
  renderAlerts();
}

function renderAlerts() {
  const ul = $("alerts");
  ul.textContent = "";
  S.alerts.forEach((a, i) => {
    const li = document.createElement("li");
    li.className = a.state;
    li.dataset.index = i;
    li.textContent = "t " + fmt(a.t, 1) + " · track #" + a.track_id + " " + a.state + " · covert " + fmt(a.score);
    li.addEventListener("click", () => openAlert(a));
    ul.appendChild(li);
  });
  $("alert-count").textContent = S.alerts.filter((a) => a.state === "raised").length;
}

function openAlert(a) {
  const d = $("alert-detail");
  d.hidden = false;
  d.textContent = "";
  const h = document.createElement("div");
  h.textContent = "Track #" + a.track_id + " " + a.state + " at t " + fmt(a.t, 1) + " s, covert score " + fmt(a.score)
    + " at (" + fmt(a.position[0], 1) + ", " + fmt(a.position[1], 1) + ")";
  d.appendChild(h);
  const tbl = document.createElement("table");
  tbl.className = "evidence";
  tbl.id = "evidence";
  const rows = Object.entries(a.evidence).sort();
  for (const [k, v] of rows) {
    const tr = tbl.insertRow();
    tr.insertCell().textContent = k;
    tr.insertCell().textContent = fmt(v, 3);
  }
  d.appendChild(tbl);
  const b = document.createElement("button");
  b.textContent = "replay the track";
  b.id = "replay";
  b.addEventListener("click", () => { S.replay = { trail: a.trail, i: 0, started: performance.now() }; S.dirty = true; });
  d.appendChild(b);
  if (a.event_id !== undefined && a.event_id !== null && a.state === "raised") {
    const link = document.createElement("a");
    link.href = "/api/events/" + a.event_id + "/figure.png";
    link.target = "_blank";
    link.id = "figure-link";
    link.textContent = " figure 3 of the moment";
    d.appendChild(link);
  }
}

function renderServices(rows) {
  const ul = $("services");
  const text = rows.map((s) => s.service + "/" + s.id + ": " + (s.alive ? s.state : "DOWN")
    + (s.restarts ? " · restarted " + s.restarts + "×" : "")).join("\n");
  if (ul.dataset.text === text) return;
  ul.dataset.text = text;
  ul.textContent = "";
  for (const s of rows) {
    const li = document.createElement("li");
    li.className = s.alive && s.state !== "silent" ? "good" : "bad";
    li.textContent = s.service + "/" + s.id + ": " + (s.alive ? s.state : "DOWN")
      + (s.restarts ? " · restarted " + s.restarts + "×" : "");
    ul.appendChild(li);
  }
}

function addNotice(n) {
  const li = document.createElement("li");
  li.textContent = new Date(n.wall * 1000).toLocaleTimeString() + " " + n.text;
  $("notices").prepend(li);
  while ($("notices").children.length > 20) $("notices").lastChild.remove();
}

function setupCameras() {
  const box = $("cameras");
  for (const cam of S.site.cameras) {
    const img = document.createElement("img");
    img.alt = cam;
    img.dataset.camera = cam;
    box.appendChild(img);
  }
  setInterval(() => {
    if (!box.parentElement.open) return;
    for (const img of box.querySelectorAll("img")) img.src = "/api/camera/" + img.dataset.camera + ".jpg?" + Date.now();
  }, 1000);
}

function loadEvents() {
  const v = $("events-since").value;
  const since = v ? new Date(v).getTime() / 1000 : null;
  S.ws.send(JSON.stringify({ type: "events", since, until: null, limit: 200 }));
}

function describe(body) {
  if (body.text) return body.text;
  return Object.entries(body)
    .filter(([k, v]) => !["trail", "evidence", "event_id", "track_id"].includes(k) && v !== null && typeof v !== "object")
    .map(([k, v]) => k + " " + (typeof v === "number" ? fmt(v) : v)).join(", ");
}

function showEvents(rows) {
  const ul = $("events");
  ul.textContent = "";
  for (const e of rows) {
    const li = document.createElement("li");
    li.textContent = new Date(e.wall * 1000).toLocaleString() + " " + e.kind
      + (e.track_id !== null ? " #" + e.track_id : "") + " " + describe(e.body);
    if (e.kind === "alert_raised") {
      const link = document.createElement("a");
      link.href = "/api/events/" + e.id + "/figure.png";
      link.target = "_blank";
      link.textContent = " [figure 3]";
      li.appendChild(link);
    }
    ul.appendChild(li);
  }
  if (!rows.length) ul.textContent = "no events in that time";
}

// -- drawing ------------------------------------------------------------------------------
function geometry(canvas) {
  const m = S.site.map;
  const s = Math.min(canvas.width / m.cols, canvas.height / m.rows);
  const ox = (canvas.width - m.cols * s) / 2, oy = (canvas.height - m.rows * s) / 2;
  const k = s / m.resolution;
  return {
    s, ox, oy, k,
    px: (x) => ox + (x - m.origin[0]) * k,
    py: (y) => oy + (m.rows * s - (y - m.origin[1]) * k),
    wx: (px) => (px - ox) / k + m.origin[0],
    wy: (py) => (m.rows * s - (py - oy)) / k + m.origin[1],
  };
}

function clickMap(ev) {
  if (!S.frame) return;
  const c = $("map");
  const r = c.getBoundingClientRect();
  const g = geometry(c);
  const x = g.wx((ev.clientX - r.left) * c.width / r.width), y = g.wy((ev.clientY - r.top) * c.height / r.height);
  let best = null, bd = 1.5;
  for (const t of S.frame.tracks) {
    const d = Math.hypot(t.x - x, t.y - y);
    if (d < bd) { bd = d; best = t.id; }
  }
  if (best !== null) select(best);
}

const COLORS = { guard: "#1f6feb", intruder: "#da3633", robot: "#8250df", unknown: "#bf5b04" };

function draw() {
  requestAnimationFrame(draw);
  if (!S.dirty && !S.replay) return;
  S.dirty = false;
  S.draws++;
  const c = $("map");
  const w = c.clientWidth, h = c.clientHeight;
  if (c.width !== w || c.height !== h) { c.width = w; c.height = h; }
  const ctx = c.getContext("2d");
  if (!S.mapImg) return;
  const g = geometry(c);
  ctx.drawImage(trailLayer(c, g), 0, 0);
  const f = S.frame;
  if (!f) return;
  const fov = S.site.fov_deg * Math.PI / 180, range = S.site.fov_range_m * g.k;
  for (const t of f.tracks) {
    const x = g.px(t.x), y = g.py(t.y), col = COLORS[t.role] || COLORS.unknown;
    if (t.role === "guard" && $("show-fov").checked && Math.hypot(t.vx, t.vy) > 0.05) {
      const a = Math.atan2(-t.vy, t.vx);
      ctx.fillStyle = "rgba(88,166,255,0.12)";
      ctx.beginPath(); ctx.moveTo(x, y); ctx.arc(x, y, range, a - fov / 2, a + fov / 2); ctx.closePath(); ctx.fill();
    }
    ellipse(ctx, g, t, col);
    ctx.fillStyle = col;
    ctx.beginPath(); ctx.arc(x, y, S.selected === t.id ? 7 : 5, 0, 2 * Math.PI); ctx.fill();
    ctx.fillText("#" + t.id + (t.score !== null ? " " + fmt(t.score) : ""), x + 8, y - 6);
  }
  if (f.robot) {
    const x = g.px(f.robot.x), y = g.py(f.robot.y);
    ctx.strokeStyle = COLORS.robot; ctx.lineWidth = 2;
    ctx.strokeRect(x - 6, y - 6, 12, 12);
    ctx.beginPath(); ctx.moveTo(x, y); ctx.lineTo(x + 14 * Math.cos(-f.robot.yaw), y + 14 * Math.sin(-f.robot.yaw)); ctx.stroke();
  }
  if (f.goal) {
    const x = g.px(f.goal.x), y = g.py(f.goal.y);
    ctx.strokeStyle = "#e3b341"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(x - 7, y - 7); ctx.lineTo(x + 7, y + 7); ctx.moveTo(x + 7, y - 7); ctx.lineTo(x - 7, y + 7); ctx.stroke();
  }
  if (S.replay) drawReplay(ctx, g);
}

// the map (and heat map) scaled once per canvas size or toggle, then copied 1:1 each frame
let bg = null, bgKey = "";
function background(c, g) {
  const heat = $("heat").checked && S.heatImg;
  const key = c.width + "x" + c.height + (heat ? "h" : "");
  if (bg && key === bgKey) return bg;
  bg = document.createElement("canvas");
  bg.width = c.width; bg.height = c.height;
  const b = bg.getContext("2d"), m = S.site.map;
  b.fillStyle = "#0d1014";
  b.fillRect(0, 0, bg.width, bg.height);
  b.imageSmoothingEnabled = false;
  b.drawImage(S.mapImg, g.ox, g.oy, m.cols * g.s, m.rows * g.s);
  if (heat) b.drawImage(S.heatImg, g.ox, g.oy, m.cols * g.s, m.rows * g.s);
  bgKey = key;
  return bg;
}

// the background with the trails on it: new trail segments are added each frame; the layer
// is redrawn whole every TRAIL_REDRAW_MS (trails of tracks gone, older points dropped) or on a change
const TRAIL_REDRAW_MS = 2000;
let layer = null, layerKey = "", layerAt = 0;
const drawnUpTo = new Map();
function trailLayer(c, g) {
  const f = S.frame, show = $("show-trails").checked;
  const roles = f ? f.tracks.map((t) => t.role).join() : "";
  const key = bgKey + (show ? "t" : "") + roles;
  const now = performance.now();
  const back = background(c, g);
  if (!layer || layer.width !== c.width || layer.height !== c.height) {
    layer = document.createElement("canvas");
    layer.width = c.width; layer.height = c.height;
  }
  const l = layer.getContext("2d");
  const whole = key !== layerKey || now - layerAt > TRAIL_REDRAW_MS;
  if (whole) {
    l.drawImage(back, 0, 0);
    drawnUpTo.clear();
    layerKey = key; layerAt = now;
  }
  if (!show || !f) return layer;
  l.lineWidth = 1.5;
  for (const role of Object.keys(COLORS)) {  // one path per colour: a few strokes, not one per track
    l.strokeStyle = COLORS[role] + "88";
    l.beginPath();
    for (const t of f.tracks) {
      const tr = S.trails.get(t.id);
      if ((COLORS[t.role] ? t.role : "unknown") !== role || !tr || tr.length < 2) continue;
      let i0 = Math.max(tr.length - TRAIL_DRAWN, 0);
      if (drawnUpTo.has(t.id)) {  // from the last point drawn (by time: the trail may have shifted)
        const tLast = drawnUpTo.get(t.id);
        let i = tr.length - 1;
        while (i > i0 && tr[i][0] > tLast) i--;
        i0 = i;
      }
      if (i0 >= tr.length - 1) continue;
      l.moveTo(g.px(tr[i0][1]), g.py(tr[i0][2]));
      for (let i = i0 + 1; i < tr.length; i++) l.lineTo(g.px(tr[i][1]), g.py(tr[i][2]));
      drawnUpTo.set(t.id, tr[tr.length - 1][0]);
    }
    l.stroke();
  }
  return layer;
}

function ellipse(ctx, g, t, col) {
  const [a, b, d] = t.cov;
  if (a === null || b === null || d === null) return;
  const tr = (a + d) / 2, det = Math.sqrt(Math.max(((a - d) / 2) ** 2 + b * b, 0));
  const l1 = tr + det, l2 = Math.max(tr - det, 0);
  const ang = 0.5 * Math.atan2(2 * b, a - d);
  ctx.strokeStyle = col + "aa"; ctx.lineWidth = 1;
  ctx.beginPath();
  ctx.ellipse(g.px(t.x), g.py(t.y), Math.max(2 * Math.sqrt(l1) * g.k, 1), Math.max(2 * Math.sqrt(l2) * g.k, 1), -ang, 0, 2 * Math.PI);
  ctx.stroke();
}

function drawReplay(ctx, g) {
  const r = S.replay, tr = r.trail;
  if (!tr || tr.length < 2) { S.replay = null; say("no recorded trail for that alert", true); return; }
  const span = tr[tr.length - 1][0] - tr[0][0];
  const elapsed = (performance.now() - r.started) / 1000 * Math.max(span / 8, 1);  // about 8 s
  const upto = tr[0][0] + elapsed;
  ctx.strokeStyle = "#ff7b72"; ctx.lineWidth = 3;
  ctx.beginPath();
  ctx.moveTo(g.px(tr[0][1]), g.py(tr[0][2]));
  let last = tr[0];
  for (const p of tr) { if (p[0] > upto) break; ctx.lineTo(g.px(p[1]), g.py(p[2])); last = p; }
  ctx.stroke();
  ctx.fillStyle = "#ff7b72";
  ctx.beginPath(); ctx.arc(g.px(last[1]), g.py(last[2]), 7, 0, 2 * Math.PI); ctx.fill();
  if (upto > tr[tr.length - 1][0] + 1) S.replay = null;
}

start();
