// The ALLIANCE view: applies the server's events (see alliance_app/view/__init__.py) and
// draws the arena, each robot's active behavior set and motivations, faults and members.
// Query parameters: t (start time, s), play (1: play at once), robot (selected robot),
// speed. The page's own state after each drawing is in #view-state (JSON), for tests.
"use strict";

const PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
                 "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"];
const IDLE = "#9a9a9a";
const WINDOW = 60; // seconds of motivation shown

const params = new URLSearchParams(location.search);
const S = {
  next: 0, live: false, loaded: false, layout: null, bodies: {}, sets: {}, order: [],
  times: [], frames: [], active: {}, mot: {}, truth: [], log: [], members: {},
  t: params.has("t") ? parseFloat(params.get("t")) : 0, pinned: params.has("t"),
  playing: params.get("play") === "1", speed: parseFloat(params.get("speed") || "1"),
  selected: params.get("robot"), follow: true,
};

function logEntry(e) { // kept in time order: faults come from another source than members
  let i = S.log.length;
  while (i > 0 && S.log[i - 1].t > e.t) i--;
  S.log.splice(i, 0, e);
}
function goneAt(robot, t) {
  const ch = S.members[robot] || [];
  const i = lastAtOrBefore(ch, t, c => c[0]);
  return i >= 0 && ch[i][1] === "leave";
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
    case "fault": logEntry({t: ev.t, cls: "fault", text: ev.label}); break;
    case "member":
      logEntry({t: ev.t, cls: "member", text: `${ev.kind} ${ev.role} ${ev.id}`});
      if (ev.role === "agent") (S.members[ev.id] = S.members[ev.id] || []).push([ev.t, ev.kind]);
      break;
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

function tasks() {
  const all = new Set();
  for (const sets of Object.values(S.sets)) for (const [, task] of sets) all.add(task);
  return [...all].sort();
}
function colourOfTask(task) {
  const ts = tasks(); const i = ts.indexOf(task);
  return i < 0 ? IDLE : PALETTE[i % PALETTE.length];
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
function colourAt(robot, t) {
  const task = taskOf(robot, activeAt(robot, t));
  return task ? colourOfTask(task) : IDLE;
}
function end() { return S.times.length ? S.times[S.times.length - 1] : 0; }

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

function drawArena(i) {
  const { scale, px } = transform();
  ctx.clearRect(0, 0, arena.width, arena.height);
  if (S.layout) {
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
      ctx.lineWidth = Math.max(2, w.thickness * scale); ctx.beginPath();
      ctx.moveTo(a, b); ctx.lineTo(c, d); ctx.stroke();
    }
    for (const f of S.layout.fixed || []) {
      ctx.fillStyle = "#777"; ctx.beginPath();
      f.corners.forEach((p, k) => { const [a, b] = px(...p); if (k) ctx.lineTo(a, b); else ctx.moveTo(a, b); });
      ctx.closePath(); ctx.fill();
    }
  }
  if (i < 0) return {};
  // trails, coloured by the task each robot had active there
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
  const drawn = {};
  for (const [id, p] of Object.entries(frame.bodies)) {
    const b = S.bodies[id] || { length: 0.3, width: 0.2, robot: false };
    const [x, y, h] = p;
    const c = Math.cos(h), s = Math.sin(h), hl = b.length / 2, hw = b.width / 2;
    const pts = [[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]].map(
      ([dx, dy]) => px(x + c * dx - s * dy, y + s * dx + c * dy));
    ctx.beginPath(); ctx.moveTo(...pts[0]); for (const q of pts.slice(1)) ctx.lineTo(...q);
    ctx.closePath();
    if (b.robot) {
      const active = activeAt(id, frame.t);
      ctx.fillStyle = colourAt(id, frame.t); ctx.fill();
      ctx.strokeStyle = id === S.selected ? "#000" : "#333"; ctx.lineWidth = id === S.selected ? 2 : 1;
      ctx.stroke();
      const [a, bb] = px(x, y), [na, nb] = px(x + c * b.length * 0.7, y + s * b.length * 0.7);
      ctx.lineWidth = 2; ctx.strokeStyle = "#000";
      ctx.beginPath(); ctx.moveTo(a, bb); ctx.lineTo(na, nb); ctx.stroke();
      ctx.fillStyle = "#000"; ctx.font = "11px sans-serif";
      ctx.fillText(`${id}: ${goneAt(id, frame.t) ? "gone" : active || "-"}`, a - 30, bb + 24);
      if (id === S.selected) drawRays(id, b, x, y, h, frame, px);
      drawn[id] = { x, y, heading: h, active, canvas: px(x, y) };
    } else {
      ctx.fillStyle = "#c8a165"; ctx.fill(); ctx.strokeStyle = "#6b4f23"; ctx.lineWidth = 1; ctx.stroke();
      drawn[id] = { x, y, heading: h };
    }
  }
  return drawn;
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

// one row a robot: its active set and its motivations over the last WINDOW seconds
const robotsDiv = document.getElementById("robots");
function ensureRows() {
  for (const id of S.order) {
    if (document.getElementById(`row-${id}`)) continue;
    const row = document.createElement("div");
    row.className = "robot"; row.id = `row-${id}`;
    row.innerHTML = `<span class="name">${id}</span><span class="active-set" data-robot="${id}">-</span>` +
      `<br><canvas width="380" height="110" data-robot="${id}"></canvas>`;
    row.onclick = () => { S.selected = S.selected === id ? null : id; render(); };
    robotsDiv.appendChild(row);
  }
}

function drawMotivation(id, t) {
  const cv = document.querySelector(`canvas[data-robot="${id}"]`);
  const g = cv.getContext("2d");
  g.clearRect(0, 0, cv.width, cv.height);
  const rows = S.mot[id] || [];
  const sets = (S.sets[id] || []).map(s => s[0]);
  if (!rows.length) return;
  const t0 = Math.max(0, t - WINDOW);
  const i1 = lastAtOrBefore(rows, t, r => r.t);
  if (i1 < 0) return;
  const theta = rows[i1].theta, top = theta * 1.15;
  const X = v => (v - t0) / WINDOW * cv.width, Y = v => cv.height - Math.min(v, top) / top * (cv.height - 4);
  // shaded while active
  const ch = S.active[id] || [];
  ch.forEach(([ts, set], k) => {
    if (!set) return;
    const te = k + 1 < ch.length ? ch[k + 1][0] : t;
    if (te < t0 || ts > t) return;
    g.fillStyle = PALETTE[sets.indexOf(set) % PALETTE.length] + "22";
    g.fillRect(X(Math.max(ts, t0)), 0, X(Math.min(te, t)) - X(Math.max(ts, t0)), cv.height);
  });
  g.setLineDash([4, 3]); g.strokeStyle = "#000"; g.lineWidth = 1;
  g.beginPath(); g.moveTo(0, Y(theta)); g.lineTo(cv.width, Y(theta)); g.stroke(); g.setLineDash([]);
  g.fillStyle = "#000"; g.font = "10px sans-serif"; g.fillText("θ", 2, Y(theta) - 2);
  let i0 = Math.max(0, lastAtOrBefore(rows, t0, r => r.t));
  sets.forEach((name, k) => {
    g.strokeStyle = PALETTE[k % PALETTE.length]; g.lineWidth = 1.2; g.beginPath();
    for (let j = i0; j <= i1; j++) {
      const v = rows[j].m[name] || 0;
      if (j === i0) g.moveTo(X(rows[j].t), Y(v)); else g.lineTo(X(rows[j].t), Y(v));
    }
    g.stroke();
    g.fillStyle = PALETTE[k % PALETTE.length]; g.fillText(name, 30 + k * 90, 10);
  });
  for (const e of S.log) {
    if (e.cls !== "fault" || e.t < t0 || e.t > t) continue;
    g.strokeStyle = "crimson"; g.setLineDash([2, 2]);
    g.beginPath(); g.moveTo(X(e.t), 0); g.lineTo(X(e.t), cv.height); g.stroke(); g.setLineDash([]);
  }
}

const slider = document.getElementById("slider");
const clock = document.getElementById("clock");
function render() {
  ensureRows();
  const e = end();
  slider.max = e.toFixed(1);
  if (S.live && S.follow && !S.pinned) S.t = e;
  S.t = Math.min(Math.max(0, S.t), e);
  slider.value = S.t;
  clock.textContent = S.t.toFixed(1);
  const i = lastAtOrBefore(S.times, S.t);
  const drawn = drawArena(i);
  const labels = {};
  for (const id of S.order) {
    const active = activeAt(id, S.t);
    const el = document.querySelector(`.active-set[data-robot="${id}"]`);
    el.textContent = goneAt(id, S.t) ? "gone" : active || "-";
    el.style.background = colourAt(id, S.t);
    labels[id] = active;
    document.getElementById(`row-${id}`).classList.toggle("selected", id === S.selected);
    drawMotivation(id, S.t);
  }
  const log = document.getElementById("log");
  const shown = S.log.filter(x => x.t <= S.t).slice(-40);
  log.innerHTML = shown.map(x => `<li class="${x.cls}">${x.t.toFixed(1)} s: ${x.text}</li>`).join("");
  const ti = lastAtOrBefore(S.truth, S.t, r => r.t);
  const prog = ti >= 0 ? Object.entries(S.truth[ti].progress).filter(([k]) => k.endsWith(".progress")) : [];
  document.getElementById("progress").textContent =
    prog.map(([k, v]) => `${k} ${(100 * v).toFixed(0)} %`).join("  ");
  document.getElementById("badge").textContent = S.live ? "live" : "replay";
  document.getElementById("badge").classList.toggle("live", S.live);
  document.getElementById("legend").innerHTML =
    tasks().map(t => `<span><i style="background:${colourOfTask(t)}"></i>${t}</span>`).join("") +
    `<span><i style="background:${IDLE}"></i>(none active)</span>`;
  const robots = {};
  for (const [id, d] of Object.entries(drawn)) if (S.bodies[id] && S.bodies[id].robot) robots[id] = d;
  document.getElementById("view-state").textContent = JSON.stringify({
    loaded: S.loaded, live: S.live, events: S.next, t: S.t, frame: i, frame_t: i >= 0 ? S.times[i] : null,
    frames: S.times.length, robots, labels, selected: S.selected,
  });
}

// ---- controls and the event feed -----------------------------------------------------
document.getElementById("play").onclick = () => {
  S.playing = !S.playing; S.pinned = false; if (S.t >= end()) S.t = 0;
  document.getElementById("play").textContent = S.playing ? "pause" : "play";
};
slider.oninput = () => { S.t = parseFloat(slider.value); S.pinned = true; S.playing = false; render(); };
document.getElementById("speed").value = String(S.speed);
document.getElementById("speed").onchange = ev => { S.speed = parseFloat(ev.target.value); };
document.getElementById("follow").onchange = ev => { S.follow = ev.target.checked; S.pinned = !S.follow; };

let last = performance.now();
setInterval(() => {
  const now = performance.now();
  if (S.playing) {
    S.t += (now - last) / 1000 * S.speed;
    if (S.t >= end() && !S.live) { S.t = end(); S.playing = false; }
    render();
  }
  last = now;
}, 50);

async function poll() {
  try {
    const r = await fetch(`events?since=${S.next}`, { cache: "no-store" });
    const d = await r.json();
    for (const ev of d.events) apply(ev);
    S.next = d.next; S.live = d.live;
    if (d.events.length === 0) S.loaded = true;
    render();
    if (d.events.length > 0) { setTimeout(poll, 0); return; }
  } catch (err) {
    // the server went away (the fleet ended): keep what was drawn
    S.live = false; S.loaded = true; render(); return;
  }
  if (S.live) setTimeout(poll, 300);
}
document.getElementById("play").textContent = S.playing ? "pause" : "play";
poll();
