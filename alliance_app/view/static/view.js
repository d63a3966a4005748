// The ALLIANCE view: applies the server's events (see alliance_app/view/__init__.py) and
// draws the arena, each robot's active behavior set and motivations, faults, members and
// mission events. Every colour comes from the server (the report's colours); none is
// computed here.
// Query parameters: t (start time, s), play (1: play at once), robot (selected robot),
// speed. The page's own state after each drawing is in #view-state (JSON), for tests.
"use strict";

const WINDOW = 60; // seconds of motivation shown
const EVENT_SHOWN = 2.5; // sim seconds a mission event stays marked at its robot
const MIN_OBJECT_PX = 9; // an object drawn smaller than this is drawn as a disc this wide
const POLL_EVERY = 50; // ms between two questions to a live server, at least
const LIVE_WAIT = 1; // s a live server may hold a question until it has news
const FREQUENT = 0.2; // a mission event kind a robot sends more often than this (per sim
// second, over the run so far, or 30 s at least) is left out of the log until asked for
const LOG_DATA = 48; // characters of a mission event's data the log shows (all on hover)

const params = new URLSearchParams(location.search);
const S = {
  next: 0, live: false, loaded: false, layout: null, bodies: {}, sets: {}, order: [],
  times: [], frames: [], active: {}, mot: {}, truth: [], log: [], members: {}, mission: [],
  colours: { sets: {}, tasks: {}, idle: "#9a9a9a", unknown: "#444444", named: {} },
  t: params.has("t") ? parseFloat(params.get("t")) : 0, pinned: params.has("t"),
  playing: false, speed: parseFloat(params.get("speed") || "1"),
  selected: params.get("robot"), follow: true, shown: { fault: true, member: true, mission: true },
  drawnLabels: {}, fills: {}, kindCount: {}, kindChosen: {},
};

function esc(s) {
  return String(s).replace(/[&<>"]/g, c => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" })[c]);
}
const RANK = { fault: 0, member: 1, mission: 2 }; // at one time: the fault, then its effects
function inOrder(list, e) { // kept in time order: the sources are not in step
  const after = (a, b) => a.t > b.t || (a.t === b.t && (RANK[a.cls] || 0) > (RANK[b.cls] || 0));
  let i = list.length;
  while (i > 0 && after(list[i - 1], e)) i--;
  list.splice(i, 0, e);
}
function goneAt(robot, t) {
  const ch = S.members[robot] || [];
  const i = lastAtOrBefore(ch, t, c => c[0]);
  return i >= 0 && ch[i][1] === "leave";
}
function dataText(data) {
  const show = v => typeof v === "number" && !Number.isInteger(v) ? v.toFixed(2) : String(v);
  return Object.entries(data || {}).filter(([, v]) => v !== "" && v !== null)
    .map(([k, v]) => `${k}=${show(v)}`).join(" ");
}

function apply(ev) {
  switch (ev.k) {
    case "layout": S.layout = ev; break;
    case "body": S.bodies[ev.id] = ev; if (ev.robot && !S.order.includes(ev.id)) S.order.push(ev.id); break;
    case "sets": S.sets[ev.robot] = ev.sets; break;
    case "frame": S.times.push(ev.t); S.frames.push(ev); break;
    case "active": (S.active[ev.robot] = S.active[ev.robot] || []).push([ev.t, ev.set]); break;
    case "mot": (S.mot[ev.robot] = S.mot[ev.robot] || []).push(ev); break;
    case "truth": S.truth.push(ev); break;
    case "fault":
      inOrder(S.log, { t: ev.t, cls: "fault", html: `fault: ${esc(ev.label)}` +
        (ev.id ? ` <span class="id">[${esc(ev.id)}]</span>` : ""), text: `fault: ${ev.label}` });
      break;
    case "member": {
      const what = ev.kind === "join" ? "joined" : "left";
      const who = ev.role === "agent" || ev.role === ev.id ? ev.id : `${ev.role} ${ev.id}`;
      const text = `${who} ${what}`;
      inOrder(S.log, { t: ev.t, cls: "member", html: esc(text), text });
      if (ev.role === "agent") (S.members[ev.id] = S.members[ev.id] || []).push([ev.t, ev.kind]);
      break;
    }
    case "mission": {
      const text = `${ev.robot}: ${ev.kind}` + (dataText(ev.data) ? ` ${dataText(ev.data)}` : "");
      const data = dataText(ev.data);
      const short = data.length > LOG_DATA ? data.slice(0, LOG_DATA - 1) + "…" : data;
      const e = { t: ev.t, cls: "mission", robot: ev.robot, kind: ev.kind, text,
        html: `<b>${esc(ev.robot)}</b>: ${esc(ev.kind)} <span title="${esc(data)}">${esc(short)}</span>` };
      inOrder(S.log, e); inOrder(S.mission, e);
      const per = S.kindCount[ev.kind] = S.kindCount[ev.kind] || {};
      per[ev.robot] = (per[ev.robot] || 0) + 1;
      break;
    }
  }
}

// the last index i with xs[i] <= t (-1 if none)
function lastAtOrBefore(xs, t, key) {
  let lo = 0, hi = xs.length - 1, ans = -1;
  while (lo <= hi) {
    const mid = (lo + hi) >> 1;
    const v = key ? key(xs[mid]) : xs[mid];
    if (v <= t) { ans = mid; lo = mid + 1; } else hi = mid - 1;
  }
  return ans;
}

function colourOfSet(set) {
  if (set === null || set === undefined) return S.colours.idle;
  return S.colours.sets[set] || S.colours.unknown;
}
function taskOf(robot, set) {
  for (const [name, task] of S.sets[robot] || []) if (name === set) return task;
  return null;
}
function activeAt(robot, t) {
  const ch = S.active[robot] || [];
  const i = lastAtOrBefore(ch, t, c => c[0]);
  return i >= 0 ? ch[i][1] : null;
}
function colourAt(robot, t) { return colourOfSet(activeAt(robot, t)); }
function end() { return S.times.length ? S.times[S.times.length - 1] : 0; }
function start() { return S.times.length ? S.times[0] : 0; }
// the frame drawn at t: the last at or before it, the first if t precedes them all
function frameAt(t) { return S.times.length ? Math.max(0, lastAtOrBefore(S.times, t)) : -1; }
function light(hex) { // whether dark text reads better than white on this colour
  const v = parseInt(hex.slice(1), 16);
  const r = (v >> 16) & 255, g = (v >> 8) & 255, b = v & 255;
  return 0.299 * r + 0.587 * g + 0.114 * b > 160;
}
function stateText(robot, t) {
  if (goneAt(robot, t)) return "gone";
  const set = activeAt(robot, t);
  return set || "(none active)";
}

// ---- drawing -------------------------------------------------------------------------
const arena = document.getElementById("arena");
const ctx = arena.getContext("2d");
function transform() {
  const w = S.layout && S.layout.arena ? S.layout.arena.width : 8;
  const h = S.layout && S.layout.arena ? S.layout.arena.height : 5;
  const m = 0.15;
  const scale = Math.min(arena.width / (w + 2 * m), arena.height / (h + 2 * m));
  return { scale, px: (x, y) => [(x + m) * scale, arena.height - (y + m) * scale] };
}

function drawLayout(scale, px) {
  if (!S.layout) return;
  for (const z of S.layout.zones) {
    const [a, b] = px(z.center[0] - z.size[0] / 2, z.center[1] + z.size[1] / 2);
    ctx.fillStyle = "#cfe8cf"; ctx.fillRect(a, b, z.size[0] * scale, z.size[1] * scale);
    ctx.fillStyle = "#5a7a5a"; ctx.font = "11px sans-serif"; ctx.fillText(z.name, a + 3, b + 12);
  }
  if (S.layout.arena) {
    const [a, b] = px(0, S.layout.arena.height);
    ctx.strokeStyle = "#000"; ctx.lineWidth = 2;
    ctx.strokeRect(a, b, S.layout.arena.width * scale, S.layout.arena.height * scale);
  }
  for (const w of S.layout.walls) {
    const [a, b] = px(...w.from), [c, d] = px(...w.to);
    ctx.strokeStyle = "#000"; ctx.lineWidth = Math.max(2, w.thickness * scale); ctx.beginPath();
    ctx.moveTo(a, b); ctx.lineTo(c, d); ctx.stroke();
  }
  for (const f of S.layout.fixed || []) {
    ctx.fillStyle = "#777"; ctx.beginPath();
    f.corners.forEach((p, k) => { const [a, b] = px(...p); if (k) ctx.lineTo(a, b); else ctx.moveTo(a, b); });
    ctx.closePath(); ctx.fill();
  }
}

function bodyPath(b, x, y, h, px) {
  const c = Math.cos(h), s = Math.sin(h), hl = b.length / 2, hw = b.width / 2;
  const pts = [[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]].map(
    ([dx, dy]) => px(x + c * dx - s * dy, y + s * dx + c * dy));
  ctx.beginPath(); ctx.moveTo(...pts[0]); for (const q of pts.slice(1)) ctx.lineTo(...q);
  ctx.closePath();
  const xs = pts.map(p => p[0]), ys = pts.map(p => p[1]);
  return { left: Math.min(...xs), right: Math.max(...xs), top: Math.min(...ys), bottom: Math.max(...ys) };
}

function drawArena(i, t) { // frame i, robots coloured and labelled as at time t
  const { scale, px } = transform();
  ctx.clearRect(0, 0, arena.width, arena.height);
  drawLayout(scale, px);
  S.drawnLabels = {}; S.fills = {};
  if (i < 0) return {};
  // trails, coloured by the set each robot had active there
  for (const id of S.order) {
    let prev = null;
    ctx.lineWidth = 2;
    for (let j = 0; j <= i; j++) {
      const p = S.frames[j].bodies[id];
      if (!p) { prev = null; continue; }
      const q = px(p[0], p[1]);
      if (prev) {
        ctx.strokeStyle = colourAt(id, S.times[j]);
        ctx.beginPath(); ctx.moveTo(prev[0], prev[1]); ctx.lineTo(q[0], q[1]); ctx.stroke();
      }
      prev = q;
    }
  }
  const frame = S.frames[i];
  const drawn = {}, boxes = {};
  const entries = Object.entries(frame.bodies);
  const isRobot = id => S.bodies[id] && S.bodies[id].robot;
  // robots first, then objects on top (a small object a robot holds stays in sight)
  for (const [id, p] of entries.filter(([id]) => isRobot(id))) {
    const b = S.bodies[id];
    const [x, y, h] = p;
    const box = bodyPath(b, x, y, h, px);
    const active = activeAt(id, t);
    ctx.fillStyle = S.fills[id] = colourAt(id, t); ctx.fill();
    ctx.strokeStyle = id === S.selected ? "#000" : "#333"; ctx.lineWidth = id === S.selected ? 2 : 1;
    ctx.stroke();
    const c = Math.cos(h), s = Math.sin(h);
    const [a, bb] = px(x, y), [na, nb] = px(x + c * b.length * 0.7, y + s * b.length * 0.7);
    ctx.lineWidth = 2; ctx.strokeStyle = "#000";
    ctx.beginPath(); ctx.moveTo(a, bb); ctx.lineTo(na, nb); ctx.stroke();
    if (id === S.selected) drawRays(id, b, x, y, h, frame, px);
    drawn[id] = { x, y, heading: h, active, canvas: [a, bb] };
    boxes[id] = box;
  }
  for (const [id, p] of entries.filter(([id]) => !isRobot(id))) {
    const b = S.bodies[id] || { length: 0.3, width: 0.2, robot: false };
    const [x, y, h] = p;
    if (Math.max(b.length, b.width) * scale < MIN_OBJECT_PX) {
      const [a, bb] = px(x, y);
      ctx.beginPath(); ctx.arc(a, bb, MIN_OBJECT_PX / 2, 0, 2 * Math.PI);
    } else {
      bodyPath(b, x, y, h, px);
    }
    ctx.fillStyle = "#c8a165"; ctx.fill(); ctx.strokeStyle = "#6b4f23"; ctx.lineWidth = 1.5; ctx.stroke();
    drawn[id] = { x, y, heading: h };
  }
  drawLabels(t, boxes);
  return drawn;
}

// one label a robot: its name (marked in the colour it is named after, if any), what it
// does, and its latest mission event; above its body, else below, else beside, inside the
// canvas and clear of the other labels where there is room
function drawLabels(t, boxes) {
  const placed = [];
  const overlaps = r => placed.some(q => r.x < q.x + q.w && q.x < r.x + r.w && r.y < q.y + q.h && q.y < r.y + r.h);
  ctx.font = "11px sans-serif";
  const lineH = 13, pad = 3;
  for (const id of S.order) {
    const box = boxes[id];
    if (!box) continue;
    const named = S.colours.named[id];
    const lines = [`${id}: ${stateText(id, t)}`];
    const ev = latestEvent(id, t);
    if (ev) lines.push(`» ${ev.kind}`);
    const mark = named ? 12 : 0;
    const w = Math.max(...lines.map((l, k) => ctx.measureText(l).width + (k === 0 ? mark : 0))) + 2 * pad;
    const h = lines.length * lineH + 2;
    const cx = (box.left + box.right) / 2;
    const fit = r => ({ ...r, x: Math.min(Math.max(2, r.x), arena.width - r.w - 2),
                              y: Math.min(Math.max(2, r.y), arena.height - r.h - 2) });
    const candidates = [
      { x: cx - w / 2, y: box.top - h - 3, w, h },
      { x: cx - w / 2, y: box.bottom + 3, w, h },
      { x: box.right + 4, y: (box.top + box.bottom) / 2 - h / 2, w, h },
      { x: box.left - w - 4, y: (box.top + box.bottom) / 2 - h / 2, w, h },
    ].map(fit);
    const r = candidates.find(c => !overlaps(c)) || candidates[0];
    placed.push(r);
    ctx.fillStyle = "rgba(255,255,255,0.85)"; ctx.fillRect(r.x, r.y, r.w, r.h);
    ctx.strokeStyle = "rgba(0,0,0,0.25)"; ctx.lineWidth = 1; ctx.strokeRect(r.x + 0.5, r.y + 0.5, r.w - 1, r.h - 1);
    if (named) {
      ctx.fillStyle = named; ctx.fillRect(r.x + pad, r.y + 3, 9, 9);
      ctx.strokeStyle = "rgba(0,0,0,0.4)"; ctx.strokeRect(r.x + pad + 0.5, r.y + 3.5, 8, 8);
    }
    lines.forEach((l, k) => {
      ctx.fillStyle = k === 0 ? "#000" : "#1d4f91";
      ctx.fillText(l, r.x + pad + (k === 0 ? mark : 0), r.y + 11 + k * lineH);
    });
    S.drawnLabels[id] = { text: lines, box: [r.x, r.y, r.w, r.h] };
  }
}

function latestEvent(robot, t) {
  const i = lastAtOrBefore(S.mission, t, e => e.t);
  for (let j = i; j >= 0 && S.mission[j].t > t - EVENT_SHOWN; j--) {
    if (S.mission[j].robot === robot && kindShown(S.mission[j].kind)) return S.mission[j];
  }
  return null;
}

function drawRays(id, b, x, y, h, frame, px) {
  const ir = (frame.ir || {})[id] || [];
  const c = Math.cos(h), s = Math.sin(h);
  b.rays.forEach(([angle, ox, oy, range], k) => {
    const sx = x + c * ox - s * oy, sy = y + s * ox + c * oy;
    const hit = ir[k] !== undefined && ir[k] !== null;
    const len = hit ? ir[k] : range;
    const ex = sx + Math.cos(h + angle) * len, ey = sy + Math.sin(h + angle) * len;
    const [a, bb] = px(sx, sy), [ea, eb] = px(ex, ey);
    ctx.strokeStyle = hit ? "#d62728" : "rgba(120,120,120,0.5)"; ctx.lineWidth = 1;
    ctx.beginPath(); ctx.moveTo(a, bb); ctx.lineTo(ea, eb); ctx.stroke();
  });
}

// one row a robot: its active set (and task) and its motivations over the last WINDOW s
const robotsDiv = document.getElementById("robots");
function ensureRows() {
  for (const id of S.order) {
    if (document.getElementById(`row-${id}`)) continue;
    const row = document.createElement("div");
    row.className = "robot"; row.id = `row-${id}`;
    row.innerHTML = `<span class="swatch" data-named="${esc(id)}" hidden></span>` +
      `<span class="name">${esc(id)}</span><span class="active-set" data-robot="${esc(id)}">-</span>` +
      `<span class="task" data-robot="${esc(id)}"></span>` +
      `<br><canvas width="388" height="128" data-robot="${esc(id)}"></canvas>`;
    row.onclick = () => { S.selected = S.selected === id ? null : id; render(); };
    robotsDiv.appendChild(row);
  }
}

function niceStep(span, n) { // a round tick step giving about n ticks over span
  const raw = span / n, mag = Math.pow(10, Math.floor(Math.log10(raw)));
  for (const m of [1, 2, 5, 10]) if (m * mag >= raw) return m * mag;
  return 10 * mag;
}

const chartLegends = {};
function drawMotivation(id, t) {
  const cv = document.querySelector(`canvas[data-robot="${id}"]`);
  const g = cv.getContext("2d");
  g.clearRect(0, 0, cv.width, cv.height);
  g.font = "10px sans-serif";
  const sets = (S.sets[id] || []).map(s => s[0]);
  // the legend: one entry a set, wrapped onto as many rows as it takes
  let lx = 4, ly = 10;
  const legend = [];
  for (const name of sets) {
    const w = 12 + g.measureText(name).width + 10;
    if (lx + w > cv.width - 4 && lx > 4) { lx = 4; ly += 12; }
    g.fillStyle = colourOfSet(name); g.fillRect(lx, ly - 7, 9, 3);
    g.fillStyle = "#333"; g.fillText(name, lx + 12, ly);
    legend.push([name, lx, ly - 9, w - 10, 12]);
    lx += w;
  }
  chartLegends[id] = legend;
  const top = ly + 6, axis = cv.height - 14, left = 18, right = cv.width - 4;
  const t0 = Math.max(0, t - WINDOW), t1 = t0 + WINDOW;
  const X = v => left + (v - t0) / (t1 - t0) * (right - left);
  // the time axis: sim seconds
  g.strokeStyle = "#999"; g.lineWidth = 1;
  g.beginPath(); g.moveTo(left, axis + 0.5); g.lineTo(right, axis + 0.5); g.stroke();
  const step = niceStep(t1 - t0, 6);
  g.fillStyle = "#666";
  for (let v = Math.ceil(t0 / step) * step; v <= t1 + 1e-9; v += step) {
    const xv = X(v);
    g.beginPath(); g.moveTo(xv, axis); g.lineTo(xv, axis + 3); g.stroke();
    const label = `${+v.toFixed(1)}`;
    const lw = g.measureText(label).width;
    g.fillText(label, Math.min(Math.max(xv - lw / 2, 0), cv.width - lw), axis + 12);
  }
  g.fillText("s", right - 6, axis - 3);
  const rows = S.mot[id] || [];
  const i1 = lastAtOrBefore(rows, t, r => r.t);
  if (i1 < 0) return;
  const theta = rows[i1].theta, ceil = theta * 1.15;
  const Y = v => axis - Math.min(v, ceil) / ceil * (axis - top);
  // shaded while a set is active, in its colour
  const ch = S.active[id] || [];
  ch.forEach(([ts, set], k) => {
    if (!set) return;
    const te = k + 1 < ch.length ? ch[k + 1][0] : t;
    if (te < t0 || ts > t) return;
    g.fillStyle = colourOfSet(set) + "26";
    g.fillRect(X(Math.max(ts, t0)), top, X(Math.min(te, t)) - X(Math.max(ts, t0)), axis - top);
  });
  g.setLineDash([4, 3]); g.strokeStyle = "#000"; g.lineWidth = 1;
  g.beginPath(); g.moveTo(left, Y(theta)); g.lineTo(right, Y(theta)); g.stroke(); g.setLineDash([]);
  g.fillStyle = "#000"; g.fillText("θ", 4, Y(theta) + 3);
  const i0 = Math.max(0, lastAtOrBefore(rows, t0, r => r.t));
  for (const name of sets) {
    g.strokeStyle = colourOfSet(name); g.lineWidth = 1.3; g.beginPath();
    for (let j = i0; j <= i1; j++) {
      const v = rows[j].m[name] || 0;
      if (j === i0) g.moveTo(X(Math.max(rows[j].t, t0)), Y(v)); else g.lineTo(X(rows[j].t), Y(v));
    }
    g.stroke();
  }
  for (const e of S.log) {
    if (e.cls !== "fault" || e.t < t0 || e.t > t) continue;
    g.strokeStyle = "crimson"; g.setLineDash([2, 2]);
    g.beginPath(); g.moveTo(X(e.t), top); g.lineTo(X(e.t), axis); g.stroke(); g.setLineDash([]);
  }
}

// the log as shown: what the filters let through, up to the page's time, a run of one
// robot's events of one kind as one line
function kindShown(kind) {
  if (kind in S.kindChosen) return S.kindChosen[kind];
  const most = Math.max(...Object.values(S.kindCount[kind] || { x: 0 }));
  return most / Math.max(30, end() - start()) <= FREQUENT;
}
function drawKinds() {
  const div = document.getElementById("kinds");
  const kinds = Object.keys(S.kindCount).sort();
  const have = [...div.querySelectorAll("input")].map(b => b.dataset.kind);
  if (have.join("\n") !== kinds.join("\n")) {
    div.innerHTML = kinds.map(k => `<label><input type="checkbox" data-kind="${esc(k)}"> ${esc(k)}` +
      ` <span class="count"></span></label>`).join("");
    for (const box of div.querySelectorAll("input")) {
      box.onchange = () => { S.kindChosen[box.dataset.kind] = box.checked; render(); };
    }
  }
  for (const box of div.querySelectorAll("input")) {
    const k = box.dataset.kind;
    box.checked = kindShown(k);
    const n = Object.values(S.kindCount[k]).reduce((a, b) => a + b, 0);
    box.parentElement.querySelector(".count").textContent = `×${n}`;
  }
  div.hidden = !S.shown.mission || kinds.length === 0;
}
function logLines(t) {
  const out = [];
  for (const e of S.log) {
    if (e.t > t) break;
    if (!S.shown[e.cls]) continue;
    if (e.cls === "mission" && !kindShown(e.kind)) continue;
    const last = out[out.length - 1];
    if (last && e.cls === "mission" && last.cls === "mission" && last.robot === e.robot && last.kind === e.kind) {
      last.count += 1; last.t = e.t; last.html = e.html; last.text = e.text;
      continue;
    }
    out.push({ ...e, count: 1 });
  }
  return out.slice(-80);
}

function legendHtml() {
  const byTask = {};
  for (const sets of Object.values(S.sets)) {
    for (const [name, task] of sets) (byTask[task] = byTask[task] || new Set()).add(name);
  }
  const sw = c => `<span class="swatch" style="background:${c}"></span>`;
  return Object.keys(byTask).sort().map(task => {
    const sets = [...byTask[task]].sort();
    const items = sets.map(n => `<span class="set">${sw(colourOfSet(n))}${esc(n)}</span>`).join("");
    return `<span class="task"><b>${esc(task)}:</b>${items}</span>`;
  }).join(" ") + ` <span class="task">${sw(S.colours.idle)}(none active)</span>`;
}

const slider = document.getElementById("slider");
const clock = document.getElementById("clock");
const playButton = document.getElementById("play");
function setPlaying(on) {
  S.playing = on;
  playButton.textContent = on ? "pause" : "play";
}
function render() {
  ensureRows();
  const e = end();
  slider.min = start().toFixed(1);
  slider.max = e.toFixed(1);
  if (S.live && S.follow && !S.pinned) S.t = e;
  // (until every event is in, the end is not known yet: a time asked for stays)
  if (S.loaded || S.live) S.t = Math.min(S.t, e);
  S.t = Math.max(0, S.t);
  slider.value = S.t;
  clock.textContent = S.t.toFixed(1);
  const i = frameAt(S.t);
  const drawn = drawArena(i, S.t);
  const labels = {};
  for (const id of S.order) {
    const active = activeAt(id, S.t);
    const el = document.querySelector(`.active-set[data-robot="${id}"]`);
    el.textContent = stateText(id, S.t);
    const bg = goneAt(id, S.t) ? S.colours.idle : colourAt(id, S.t);
    el.style.background = bg; el.style.color = light(bg) ? "#000" : "#fff";
    const task = active ? taskOf(id, active) : null;
    document.querySelector(`.task[data-robot="${id}"]`).textContent =
      task && task !== active ? `task ${task}` : "";
    const mark = document.querySelector(`.swatch[data-named="${id}"]`);
    const named = S.colours.named[id];
    mark.hidden = !named; if (named) mark.style.background = named;
    labels[id] = active;
    document.getElementById(`row-${id}`).classList.toggle("selected", id === S.selected);
    drawMotivation(id, S.t);
  }
  drawKinds();
  const log = document.getElementById("log");
  const lines = logLines(S.t);
  log.innerHTML = lines.map(x => `<li class="${x.cls}">${x.t.toFixed(1)} s: ${x.html}` +
    (x.count > 1 ? ` <span class="count">×${x.count}</span>` : "") + "</li>").join("");
  log.scrollTop = log.scrollHeight;
  const ti = lastAtOrBefore(S.truth, S.t, r => r.t);
  const prog = ti >= 0 ? Object.entries(S.truth[ti].progress).filter(([k]) => k.endsWith("progress")) : [];
  document.getElementById("progress").textContent =
    prog.map(([k, v]) => `${k} ${(100 * Math.min(1, Math.max(0, v))).toFixed(0)} %`).join("  ");
  document.getElementById("badge").textContent = S.live ? "live" : "replay";
  document.getElementById("badge").classList.toggle("live", S.live);
  document.getElementById("follow-label").hidden = !S.live;
  document.getElementById("legend").innerHTML = legendHtml();
  const robots = {};
  for (const [id, d] of Object.entries(drawn)) if (S.bodies[id] && S.bodies[id].robot) robots[id] = d;
  document.getElementById("view-state").textContent = JSON.stringify({
    loaded: S.loaded, live: S.live, events: S.next, t: S.t, frame: i, frame_t: i >= 0 ? S.times[i] : null,
    frames: S.times.length, robots, labels, selected: S.selected, playing: S.playing,
    button: playButton.textContent, follow_shown: !document.getElementById("follow-label").hidden, fills: S.fills, drawn_labels: S.drawnLabels,
    canvas: [arena.width, arena.height], set_colours: S.colours.sets, chart_legends: chartLegends,
    log: lines.map(x => ({ t: x.t, cls: x.cls, text: x.text, count: x.count })),
    kinds_shown: Object.fromEntries(Object.keys(S.kindCount).map(k => [k, kindShown(k)])),
  });
}

// ---- controls and the event feed -----------------------------------------------------
playButton.onclick = () => {
  if (!S.playing && !S.live && S.t >= end()) S.t = start(); // from the start again
  S.pinned = false;
  setPlaying(!S.playing);
  render();
};
slider.oninput = () => { S.t = parseFloat(slider.value); S.pinned = true; setPlaying(false); render(); };
document.getElementById("speed").value = String(S.speed);
document.getElementById("speed").onchange = ev => { S.speed = parseFloat(ev.target.value); };
document.getElementById("follow").onchange = ev => { S.follow = ev.target.checked; S.pinned = !S.follow; render(); };
for (const box of document.querySelectorAll("#filters input")) {
  box.onchange = () => { S.shown[box.dataset.cls] = box.checked; render(); };
}

let last = performance.now();
setInterval(() => {
  const now = performance.now();
  // playing moves time on once there is something to show; a replay stops at its end
  // only once all of it is in
  if (S.playing && S.times.length) {
    S.t = Math.max(S.t, start()) + (now - last) / 1000 * S.speed;
    if (!S.live && S.loaded && S.t >= end()) { S.t = end(); setPlaying(false); }
    render();
  }
  last = now;
}, 50);

async function poll() {
  const asked = performance.now();
  let d;
  try {
    const wait = S.live && S.loaded ? `&wait=${LIVE_WAIT}` : "";
    const r = await fetch(`events?since=${S.next}${wait}`, { cache: "no-store" });
    d = await r.json();
  } catch (err) {
    // the server went away (the fleet ended): keep what was drawn
    S.live = false; S.loaded = true; render(); return;
  }
  for (const ev of d.events) apply(ev);
  if (d.colours) S.colours = d.colours;
  S.next = d.next; S.live = d.live;
  if (!d.more) S.loaded = true;
  render();
  if (d.more) setTimeout(poll, 0);
  else if (S.live) setTimeout(poll, Math.max(0, POLL_EVERY - (performance.now() - asked)));
}
setPlaying(params.get("play") === "1");
poll();
