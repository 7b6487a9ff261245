/* pinsert view: the page. Everything it shows comes from the server's JSON (see server.py). */
"use strict";

const S = {
  meta: null, tick: 0, t: 0, state: null, selected: null, folded: new Set(),
  view: null, // the timeline's [t0, t1]
  playing: false, lastFrame: 0, playAcc: 0,
  inflight: false, wanted: null, boundaries: [], frames: [], plots: [], chosen: new Set(),
  live: false, lastMeta: 0,
};
const $ = (id) => document.getElementById(id);
const NS = "http://www.w3.org/2000/svg";
const COLORS = { RUNNING: "#2563eb", SUCCESS: "#16a34a", FAILURE: "#dc2626", INVALID: "#d97706" };

function el(tag, attrs, parent, text) {
  const e = tag.startsWith("svg:") ? document.createElementNS(NS, tag.slice(4)) : document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  if (text !== undefined) e.textContent = text;
  if (parent) parent.appendChild(e);
  return e;
}
async function getJSON(url) {
  const r = await fetch(url, { cache: "no-store" });
  if (!r.ok) throw new Error(url + ": " + r.status);
  return r.json();
}
const fmt = (v) => (typeof v === "number" ? (Number.isInteger(v) ? String(v) : v.toFixed(3)) : JSON.stringify(v));
function short(v, n = 160) {
  const s = typeof v === "string" ? v : JSON.stringify(v);
  return s === undefined ? "" : s.length > n ? s.slice(0, n - 1) + "…" : s;
}

// ------------------------------------------------------------------ the outline

async function loadMeta() {
  const m = await getJSON("/api/meta");
  if (m.waiting) {
    $("outcome").textContent = "waiting for the tick log in " + m.waiting;
    await new Promise((r) => setTimeout(r, 300));
    return loadMeta();
  }
  const first = S.meta === null;
  S.meta = m;
  S.lastMeta = performance.now();
  const b = new Set();
  for (const s of m.spans) { b.add(s.start); if (s.end !== null) b.add(s.end); }
  S.boundaries = [...b].sort((x, y) => x - y);
  S.frames = m.frames;
  $("runname").textContent = m.run;
  $("scrubber").min = m.first_tick; $("scrubber").max = m.last_tick;
  outcome();
  if (!m.details_ready) setTimeout(loadMeta, 400);
  if (first) {
    S.live = m.live;
    $("livebox").hidden = !m.live;
    S.view = [m.t0, Math.max(m.last_t, m.t0 + 1)];
    buildTree();
    buildSignalChoices();
    renderFailures();
    for (const n of m.nodes) if (n.recovery) S.folded.add(n.id);
    layoutTree();
    const start = m.live ? m.last_tick : m.first_tick;
    await seek(start);
  } else {
    if (S.selected !== null) renderDetails();
    if (!S.zoomed) S.view = [m.t0, Math.max(m.last_t, m.t0 + 1)];
    renderFailures();
    drawTimeline();
  }
}

function outcome() {
  const m = S.meta, o = $("outcome");
  const inserted = m.wires.filter((w) => w.inserted).length;
  const wires = m.wires.length ? ` · ${inserted}/${m.wires.length} wires inserted` : "";
  const nf = m.failures.length ? ` · ${m.failures.length} skill failure${m.failures.length > 1 ? "s" : ""}` : "";
  if (m.end) {
    o.textContent = `tree ${m.end.status} (${m.end.reason || ""})${wires}${nf}`;
    o.className = "badge " + (m.end.status === "SUCCESS" && (!m.wires.length || inserted === m.wires.length) ? "SUCCESS" : "FAILURE");
  } else {
    o.textContent = (m.live ? "running" : "no end record") + wires + nf;
    o.className = "badge RUNNING";
  }
  o.dataset.end = m.end ? m.end.status : "";
  $("livestate").textContent = m.live ? (m.end ? "run ended" : `tick ${m.last_tick}`) : "";
}

// ------------------------------------------------------------------ the tree

function children(id) { return S.meta.nodes.filter((n) => n.parent === id).map((n) => n.id); }
let KIDS = [];
function buildTree() {
  KIDS = S.meta.nodes.map(() => []);
  for (const n of S.meta.nodes) if (n.parent !== null && n.parent !== undefined) KIDS[n.parent].push(n.id);
  layoutTree();
}
const BOX_W = 160, BOX_H = 32, COL = 184, ROW = 34;

function layoutTree() {
  const pos = {};
  let row = 0, maxDepth = 0;
  function place(id, depth) {
    maxDepth = Math.max(maxDepth, depth);
    const kids = S.folded.has(id) ? [] : KIDS[id];
    if (!kids.length) { pos[id] = { x: depth * COL, y: row * ROW }; row += 1; return; }
    for (const k of kids) place(k, depth + 1);
    const a = pos[kids[0]].y, b = pos[kids[kids.length - 1]].y;
    pos[id] = { x: depth * COL, y: (a + b) / 2 };
  }
  place(0, 0);
  const svg = el("svg:svg", { width: (maxDepth + 1) * COL + 20, height: row * ROW + 10, id: "tree-svg" });
  const edges = el("svg:g", {}, svg), boxes = el("svg:g", {}, svg);
  for (const n of S.meta.nodes) {
    const p = pos[n.id];
    if (!p) continue;
    if (n.parent !== null && n.parent !== undefined && pos[n.parent]) {
      const q = pos[n.parent];
      const x1 = q.x + BOX_W + 6, y1 = q.y + BOX_H / 2, x2 = p.x + 6, y2 = p.y + BOX_H / 2, mx = (x1 + x2) / 2;
      el("svg:path", { d: `M${x1},${y1} C${mx},${y1} ${mx},${y2} ${x2},${y2}`, class: "edge", "data-child": n.id }, edges);
    }
    const g = el("svg:g", { class: "node", "data-id": n.id, "data-status": "INVALID", transform: `translate(${p.x + 6},${p.y + 4})` }, boxes);
    const title = el("svg:title", {}, g, `${n.name}\n${n.kind}${n.loc ? "\n" + n.loc : ""}`);
    void title;
    el("svg:rect", { width: BOX_W, height: BOX_H - 4 }, g);
    el("svg:text", { x: 8, y: 12 }, g, short(n.name, 24));
    el("svg:text", { x: 8, y: 24, class: "kind" }, g, short(kindLabel(n), 30));
    if (KIDS[n.id].length) {
      const f = el("svg:g", { class: "folder", transform: `translate(${BOX_W - 18},7)` }, g);
      el("svg:rect", { width: 14, height: 14, class: "fold", rx: 2 }, f);
      el("svg:text", { x: 7, y: 11, "text-anchor": "middle", class: "foldtxt" }, f, S.folded.has(n.id) ? "+" : "−");
      if (S.folded.has(n.id)) el("svg:text", { x: BOX_W - 22, y: 24, "text-anchor": "end", class: "kind" }, g, `${countBelow(n.id)} folded`);
      f.addEventListener("click", (ev) => { ev.stopPropagation(); toggleFold(n.id); });
    }
    g.addEventListener("click", () => selectNode(n.id));
  }
  const box = $("tree");
  box.replaceChildren(svg);
  paintTree();
}
function kindLabel(n) {
  if (n.kind === "behaviour" || n.kind.startsWith("skill")) return (n.kind.startsWith("skill:") ? n.kind.slice(6) : n.type) + " · skill";
  return n.kind;
}
function countBelow(id) { let c = 0; for (const k of KIDS[id]) c += 1 + countBelow(k); return c; }
function toggleFold(id) { if (S.folded.has(id)) S.folded.delete(id); else S.folded.add(id); layoutTree(); }
function unfoldTo(id) {
  let changed = false;
  for (let p = S.meta.nodes[id].parent; p !== null && p !== undefined; p = S.meta.nodes[p].parent) {
    if (S.folded.delete(p)) changed = true;
  }
  if (changed) layoutTree();
}
function paintTree() {
  if (!S.state) return;
  const st = S.state.status;
  for (const g of document.querySelectorAll("#tree .node")) {
    const id = +g.dataset.id;
    g.dataset.status = st[id] || "INVALID";
    g.classList.toggle("selected", id === S.selected);
  }
  for (const e of document.querySelectorAll("#tree .edge")) e.classList.toggle("live", st[+e.dataset.child] === "RUNNING");
}
function scrollTreeTo(id) {
  const g = document.querySelector(`#tree .node[data-id="${id}"]`), panel = $("tree-panel");
  if (!g) return;
  const m = /translate\(([-\d.]+),([-\d.]+)\)/.exec(g.getAttribute("transform"));
  if (!m) return;
  const x = +m[1], y = +m[2];
  const left = panel.scrollLeft, top = panel.scrollTop, w = panel.clientWidth, h = panel.clientHeight - 30;
  if (x < left || x + BOX_W > left + w) panel.scrollLeft = Math.max(0, x + BOX_W - w + 20);
  if (y < top || y + BOX_H > top + h) panel.scrollTop = Math.max(0, y - h / 2);
}
function selectNode(id, scroll) {
  S.selected = id;
  unfoldTo(id);
  paintTree();
  renderDetails();
  if (scroll) scrollTreeTo(id);
}

// ------------------------------------------------------------------ the node's details

function pathOf(id) {
  const names = [];
  for (let p = id; p !== null && p !== undefined; p = S.meta.nodes[p].parent) names.unshift(S.meta.nodes[p].name);
  return names.join(" / ");
}
function renderDetails() {
  const box = $("details");
  const id = S.selected;
  if (id === null || !S.state) return;
  const n = S.meta.nodes[id], st = S.state.status[id];
  box.dataset.node = id;
  box.replaceChildren();
  const h = el("h3", {}, box, n.name + " ");
  el("span", { class: "status " + st, id: "detail-status" }, h, st);
  el("div", { class: "path" }, box, pathOf(id));
  el("div", { class: "loc" }, box, n.loc ? n.loc : "(no FILE:LINE recorded)");
  el("div", { class: "muted" }, box, `${kindLabel(n)} · ${n.type}${n.subtree && n.subtree !== "/" ? " · subtree " + n.subtree : ""}`);
  const fb = S.state.feedback[id];
  if (fb) el("p", {}, box, "feedback: " + fb);
  const params = Object.entries(n.params || {}).filter(([, v]) => v !== null);
  if (params.length) {
    const t = el("table", {}, box);
    const hd = el("tr", {}, t); el("th", { colspan: 2 }, hd, "parameters");
    for (const [k, v] of params) { const r = el("tr", {}, t); el("td", {}, r, k); el("td", { class: "v" }, r, short(v)); }
  }
  if ((n.ports || []).length) {
    const t = el("table", {}, box);
    const hd = el("tr", {}, t);
    el("th", {}, hd, "port"); el("th", {}, hd, "key"); el("th", {}, hd, `value at tick ${S.state.tick}`);
    const written = new Set(S.state.written);
    for (const p of n.ports) {
      const r = el("tr", { class: written.has(p.key) ? "written" : "" }, t);
      el("td", {}, r, (p.dir === "in" ? "← " : "→ ") + p.port);
      el("td", { class: "v" }, r, p.key.includes("/_const/") ? "(constant)" : p.key);
      const has = Object.prototype.hasOwnProperty.call(S.state.blackboard, p.key);
      el("td", { class: "v" }, r, has ? short(S.state.blackboard[p.key], 240) + (written.has(p.key) ? "  (written this tick)" : "") : "(not set)");
    }
  } else if (!S.meta.details_note) {
    el("p", { class: "muted" }, box, "No ports.");
  }
  if (S.meta.details_note) el("p", { class: "muted" }, box, S.meta.details_note);
  const mine = S.meta.failures.filter((f) => f.node === id);
  if (mine.length) el("p", {}, box, `failed ${mine.length}×; first at tick ${mine[0].tick}: ${mine[0].message}`);
}

function nodeLink(id, parent, text) {
  const a = el("a", { class: "node-link", "data-id": id }, parent, text || S.meta.nodes[id].name);
  a.addEventListener("click", () => selectNode(id, true));
  return a;
}
function renderRunning() {
  const ul = $("running");
  ul.replaceChildren();
  const run = S.state.running;
  const leafish = run.filter((i) => !KIDS[i].some((k) => run.includes(k)));
  if (!run.length) el("li", { class: "muted" }, ul, "nothing is running");
  for (const i of leafish) {
    const li = el("li", {}, ul);
    nodeLink(i, li);
    el("span", { class: "muted" }, li, " — " + pathOf(i).split(" / ").slice(0, -1).slice(-3).join(" / "));
  }
}
function renderFailures() {
  const ol = $("failures");
  ol.replaceChildren();
  $("nfail").textContent = S.meta.failures.length ? `(${S.meta.failures.length})` : "(none)";
  for (const [k, f] of S.meta.failures.entries()) {
    const li = el("li", { "data-index": k }, ol);
    const a = el("a", { class: "node-link failure-link", "data-tick": f.tick }, li, `${f.name} · tick ${f.tick} · ${f.t.toFixed(3)} s`);
    a.addEventListener("click", () => gotoFailure(k));
    if (f.message) el("span", { class: "msg" }, li, f.message);
  }
}
function stopFollowing() { $("follow").checked = false; }  // a person chose a tick: the live run no longer moves it
async function gotoFailure(k) {
  stopFollowing();
  const f = S.meta.failures[k];
  await seek(f.tick);
  selectNode(f.node, true);
}

// ------------------------------------------------------------------ the timeline

const LANE_H = 20, LABEL_W = 120, AXIS_H = 16;
function lanes() {
  const m = S.meta;
  if (!m.wires.length) return [{ label: "run", t0: m.t0, t1: m.last_t, wire: null }];
  const out = [{ label: "setup", t0: m.t0, t1: m.wires[0].t0, wire: null }];
  for (const w of m.wires) {
    out.push({ label: `W${String(w.seq).padStart(2, "0")} hole ${w.hole}`, t0: w.t0, t1: w.t1 === null ? m.last_t : w.t1,
      wire: w, ok: w.inserted });
  }
  return out;
}
function laneOf(ls, t) {
  let k = 0;
  for (let i = 0; i < ls.length; i++) if (t >= ls[i].t0 - 1e-9) k = i;
  return k;
}
function drawTimeline() {
  const box = $("timeline"), m = S.meta;
  if (!m) return;
  const W = box.clientWidth || 1000;
  // Only the cursor moves when neither the window nor the run changed: the lanes are not drawn again.
  const key = [W, ...S.view, m.last_tick, m.spans.length, m.failures.length].join(",");
  const cursor = document.getElementById("tl-cursor");
  if (cursor && S.tlKey === key) {
    const cx = S.tlx.x(S.t);
    cursor.setAttribute("x1", cx); cursor.setAttribute("x2", cx);
    return;
  }
  S.tlKey = key;
  const ls = lanes();
  const H = AXIS_H + ls.length * LANE_H + 4;
  const [v0, v1] = S.view;
  const x = (t) => LABEL_W + ((t - v0) / (v1 - v0)) * (W - LABEL_W - 8);
  const svg = el("svg:svg", { width: W, height: H });
  const axis = el("svg:g", { class: "axis" }, svg);
  const step = niceStep((v1 - v0) / 10);
  for (let t = Math.ceil(v0 / step) * step; t <= v1; t += step) {
    el("svg:line", { x1: x(t), x2: x(t), y1: AXIS_H - 4, y2: H }, axis);
    el("svg:text", { x: x(t) + 2, y: 10 }, axis, `${+t.toFixed(3)} s`);
  }
  ls.forEach((l, i) => {
    const y = AXIS_H + i * LANE_H;
    el("svg:rect", { x: 0, y, width: W, height: LANE_H, class: "lane-bg" + (i % 2 ? " alt" : "") }, svg);
    const lab = el("svg:text", { x: 4, y: y + 14 }, svg, l.label);
    if (l.wire) lab.setAttribute("fill", l.ok ? "#166534" : "#991b1b");
    if (l.wire && !l.ok) el("svg:title", {}, lab, l.wire.reason || "not inserted");
  });
  const clip = el("svg:clipPath", { id: "tl-clip" }, svg);
  el("svg:rect", { x: LABEL_W, y: 0, width: W - LABEL_W, height: H }, clip);
  const g = el("svg:g", { "clip-path": "url(#tl-clip)" }, svg);
  for (const r of m.recoveries || []) {
    const i = laneOf(ls, r.t0), y = AXIS_H + i * LANE_H;
    const t1 = r.t1 === null ? m.last_t : r.t1;
    const rr = el("svg:rect", { x: x(r.t0), y: y + 1, width: Math.max(2, x(t1) - x(r.t0)), height: LANE_H - 2, class: "recovery" }, g);
    el("svg:title", {}, rr, `recovery branch: ${m.nodes[r.node].name} (${r.outcome})`);
  }
  for (const s of m.spans) {
    const t1 = s.t1 === null ? m.last_t : s.t1;
    if (t1 < v0 || s.t0 > v1) continue;
    const i = laneOf(ls, s.t0), y = AXIS_H + i * LANE_H;
    const alt = (S.alt = !S.alt);
    const w = Math.max(1.5, x(t1) - x(s.t0));
    const fill = s.outcome === "SUCCESS" && alt ? "#4ade80" : COLORS[s.outcome] || "#64748b";
    const r = el("svg:rect", { x: x(s.t0), y: y + 3, width: w, height: LANE_H - 6, fill, class: "bar", "data-node": s.node }, g);
    if (w > 70) el("svg:text", { x: x(s.t0) + 3, y: y + 14, class: "bar-label" }, g, short(m.nodes[s.node].name, Math.floor(w / 6.2)));
    el("svg:title", {}, r, `${m.nodes[s.node].name}: ${s.outcome}, ${(t1 - s.t0).toFixed(3)} s (ticks ${s.start}-${s.end ?? "…"})`);
  }
  // drawn last to first: where marks overlap, the earlier failure is on top (and takes the click)
  [...m.failures.entries()].reverse().forEach(([k, f]) => {
    const i = laneOf(ls, f.t), y = AXIS_H + i * LANE_H, cx = x(f.t);
    const p = el("svg:path", { d: `M${cx - 5},${y} L${cx + 5},${y} L${cx},${y + 8} Z`, class: "fail-mark", "data-index": k, "data-tick": f.tick }, g);
    el("svg:title", {}, p, `failure: ${f.name} at tick ${f.tick}: ${f.message}`);
    p.addEventListener("click", (ev) => { ev.stopPropagation(); gotoFailure(k); });
  });
  el("svg:line", { x1: x(S.t), x2: x(S.t), y1: AXIS_H - 4, y2: H, class: "cursor", id: "tl-cursor" }, svg);
  box.replaceChildren(svg);
  S.tlx = { x, W, v0, v1 };
}
function niceStep(raw) {
  const p = Math.pow(10, Math.floor(Math.log10(raw || 1)));
  for (const m of [1, 2, 5, 10]) if (raw <= m * p) return m * p;
  return 10 * p;
}
function timelineEvents() {
  const box = $("timeline");
  let drag = null;
  const tAt = (ev) => {
    const r = box.getBoundingClientRect(), { W, v0, v1 } = S.tlx;
    return v0 + ((ev.clientX - r.left - LABEL_W) / (W - LABEL_W - 8)) * (v1 - v0);
  };
  box.addEventListener("mousedown", (ev) => { drag = { x: ev.clientX, view: [...S.view], moved: false }; });
  window.addEventListener("mousemove", (ev) => {
    if (!drag) return;
    const dx = ev.clientX - drag.x;
    if (Math.abs(dx) > 3) drag.moved = true;
    if (!drag.moved) return;
    const span = drag.view[1] - drag.view[0], dt = (-dx / (S.tlx.W - LABEL_W)) * span;
    S.view = [drag.view[0] + dt, drag.view[1] + dt]; S.zoomed = true;
    drawTimeline(); syncPlots();
  });
  window.addEventListener("mouseup", async (ev) => {
    if (drag && !drag.moved && ev.target.closest && ev.target.closest("#timeline") && !ev.target.classList.contains("fail-mark")) {
      const t = tAt(ev);
      const { tick } = await getJSON(`/api/tick?t=${t}`);
      stopFollowing();
      seek(tick);
    }
    drag = null;
  });
  box.addEventListener("wheel", (ev) => {
    ev.preventDefault();
    const t = tAt(ev), k = ev.deltaY > 0 ? 1.25 : 0.8;
    const [v0, v1] = S.view;
    S.view = [t - (t - v0) * k, t + (v1 - t) * k]; S.zoomed = true;
    drawTimeline(); syncPlots();
  }, { passive: false });
  box.addEventListener("dblclick", () => {
    S.view = [S.meta.t0, Math.max(S.meta.last_t, S.meta.t0 + 1)]; S.zoomed = false; drawTimeline(); syncPlots();
  });
}

// ------------------------------------------------------------------ seeking

async function seek(tick) {
  const m = S.meta;
  tick = Math.max(m.first_tick, Math.min(m.last_tick, Math.round(tick)));
  S.wanted = tick;
  if (S.inflight) return;
  S.inflight = true;
  try {
    while (S.wanted !== null) {
      const want = S.wanted;
      S.wanted = null;
      S.state = await getJSON(`/api/state?tick=${want}`);
      S.tick = S.state.tick; S.t = S.state.t;
      render();
    }
  } finally {
    S.inflight = false;
  }
}
function render() {
  $("tick").textContent = S.tick;
  $("time").textContent = S.t.toFixed(3);
  $("scrubber").value = S.tick;
  document.body.dataset.tick = S.tick;
  if ($("unfold-running").checked) {
    let changed = false;
    for (const i of S.state.running) {
      for (let p = S.meta.nodes[i].parent; p !== null && p !== undefined; p = S.meta.nodes[p].parent) if (S.folded.delete(p)) changed = true;
    }
    if (changed) layoutTree();
    const deepest = S.state.running.filter((i) => !KIDS[i].some((k) => S.state.running.includes(k)));
    const key = deepest.join(",");
    if (deepest.length && key !== S.followed) { S.followed = key; scrollTreeTo(deepest[deepest.length - 1]); }
  }
  paintTree();
  if (S.selected !== null) renderDetails();
  renderRunning();
  renderCamera();
  // keep the cursor in view while stepping or playing
  if (S.view && (S.t < S.view[0] || S.t > S.view[1])) {
    const span = S.view[1] - S.view[0];
    S.view = [S.t - span / 2, S.t + span / 2];
  }
  drawTimeline();
  syncPlots();
  scheduleTransitions();
}

// ------------------------------------------------------------------ the camera

function frameIndex() {
  let k = -1;
  for (let i = 0; i < S.frames.length; i++) if (S.frames[i].tick <= S.tick) k = i;
  return k;
}
function renderCamera(k) {
  const box = $("camera");
  if (k === undefined) k = frameIndex();
  S.frameShown = k;
  if (k < 0) {
    box.replaceChildren(el("p", { class: "muted" }, null,
      S.frames.length ? "No frame saved up to this tick." : "This run saved no frames (a tree run, or a job run with no debug frames)."));
    return;
  }
  const f = S.frames[k];
  let img = box.querySelector("img");
  if (!img || img.dataset.file !== f.file) {
    box.replaceChildren();
    const a = el("a", { href: "/file/" + f.file, target: "_blank" }, box);
    img = el("img", { id: "frame", src: "/file/" + f.file, alt: f.file, "data-file": f.file }, a);
    el("div", { class: "caption", id: "frame-caption" }, box);
  }
  const cap = box.querySelector(".caption");
  const age = S.t - f.t;
  cap.replaceChildren();
  el("span", {}, cap, `${f.file} · ${f.what} · saved at tick ${f.tick} (${f.t.toFixed(3)} s)`);
  if (age > 0.0005) el("span", { class: "stale" }, cap, ` · ${age.toFixed(3)} s before the selected time`);
}

// ------------------------------------------------------------------ signals

const GROUPS = [
  { title: "force (N)", test: (n) => /force/i.test(n) && !/limit/.test(n) && !/\.state/.test(n), limits: true },
  { title: "axes (mm)", test: (n) => /robot[._]|wrist[._]|\.robot_y|contact_y/.test(n) && !/\.state/.test(n) },
  { title: "beams, gripper and lights", test: (n) => /^trace: (platform.*beam|platform\[|.*light|gripper)/.test(n) },
];
function buildSignalChoices() {
  const box = $("signal-choices");
  box.replaceChildren();
  const names = S.meta.signals.filter((n) => !GROUPS.some((g) => g.test(n)));
  for (const n of names) {
    const l = el("label", {}, box);
    const c = el("input", { type: "checkbox", value: n }, l);
    l.appendChild(document.createTextNode(" " + n));
    c.addEventListener("change", () => { if (c.checked) S.chosen.add(n); else S.chosen.delete(n); buildPlots(); });
  }
  const box_ = S.meta.signals.some((n) => n.startsWith("black box:"));
  const trace = S.meta.signals.some((n) => n.startsWith("trace:"));
  $("signals-note").textContent = (trace
    ? "trace: what the skills read from the cell over the whole run (signals.jsonl; a force at its peak per period)"
    : "This run has no signal trace (signals.jsonl): plotted are the values the skills wrote to the blackboard and the records' events") +
    (box_ ? "; black box: the last seconds before each failure." : ".");
  buildPlots();
}
async function buildPlots() {
  // the signals of the window shown, with half a window to spare on each side
  const [v0, v1] = S.view || [S.meta.t0, S.meta.last_t];
  const spare = (v1 - v0) / 2;
  S.sigRange = [v0 - spare, v1 + spare];
  const data = await getJSON(`/api/signals?t0=${S.sigRange[0]}&t1=${S.sigRange[1]}`);
  S.signalData = data;
  const box = $("plots");
  for (const p of S.plots) p.destroy();
  S.plots = [];
  box.replaceChildren();
  const groups = GROUPS.map((g) => ({ ...g, names: S.meta.signals.filter(g.test) }));
  if (S.chosen.size) groups.push({ title: "chosen values", names: [...S.chosen] });
  const width = Math.max(300, box.clientWidth - 8);
  for (const g of groups) {
    if (!g.names.length && !(g.limits && S.meta.limits.force_limit_n)) continue;
    const xs = new Set([Math.max(S.meta.t0, S.sigRange[0]), Math.min(S.meta.last_t, S.sigRange[1])]);
    for (const n of g.names) for (const [t] of data[n] || []) xs.add(t);
    const x = [...xs].sort((a, b) => a - b);
    const cols = g.names.map((n) => stepValues(x, data[n] || []));
    const series = [{}].concat(g.names.map((n, i) => ({ label: n.replace(/^\//, ""), stroke: PALETTE[i % PALETTE.length], width: 1.5,
      paths: uPlot.paths.stepped({ align: 1 }), points: { show: (data[n] || []).length < 300, size: 5 } })));
    const lim = g.limits ? S.meta.limits : {};
    const opts = {
      title: g.title, width, height: 150, series, scales: { x: { time: false } },
      legend: { live: false },
      axes: [{ size: 28 }, { size: 44 }],
      cursor: { drag: { x: false, y: false } },
      hooks: { draw: [(u) => drawOverlay(u, lim)], setScale: [(u) => setTimeout(syncPlots, 0)] },
    };
    if (lim.force_limit_n) opts.scales.y = { range: (u, mn, mx) => [0, Math.max(mx || 0, lim.force_limit_n) * 1.08] };
    const div = el("div", { class: "plot" }, box);
    S.plots.push(new uPlot(opts, [x, ...cols], div));
  }
  syncPlots();
}
const PALETTE = ["#2563eb", "#dc2626", "#16a34a", "#9333ea", "#ea580c", "#0891b2", "#4d7c0f", "#be185d", "#475569"];
function stepValues(x, points) {
  const out = new Array(x.length).fill(null);
  let j = -1;
  for (let i = 0; i < x.length; i++) {
    while (j + 1 < points.length && points[j + 1][0] <= x[i]) j++;
    out[i] = j >= 0 ? points[j][1] : null;
  }
  return out;
}
function drawOverlay(u, lim) {
  const ctx = u.ctx, { left, top, width, height } = u.bbox;
  ctx.save();
  const hline = (v, color, label) => {
    const y = u.valToPos(v, "y", true);
    if (y < top || y > top + height) return;
    ctx.strokeStyle = color; ctx.setLineDash([6, 4]); ctx.lineWidth = 1.5;
    ctx.beginPath(); ctx.moveTo(left, y); ctx.lineTo(left + width, y); ctx.stroke();
    ctx.fillStyle = color; ctx.font = `${11 * devicePixelRatio}px sans-serif`; ctx.fillText(label, left + 4, y - 4);
  };
  let lastLabel = -Infinity;
  for (const mk of lim.force_limit_n ? S.meta.marks || [] : []) {
    const x = u.valToPos(mk.t, "x", true);
    if (x < left || x > left + width) continue;
    ctx.strokeStyle = "#7c3aed"; ctx.setLineDash([2, 3]); ctx.lineWidth = 1.5;
    ctx.beginPath(); ctx.moveTo(x, top); ctx.lineTo(x, top + height); ctx.stroke();
    ctx.fillStyle = "#7c3aed"; ctx.font = `${10 * devicePixelRatio}px sans-serif`;
    const text = mk.label, w = ctx.measureText(text).width;
    if (x - lastLabel > w + 8) { ctx.fillText(text, x + 3, top + 12 * devicePixelRatio); lastLabel = x; }
  }
  if (lim.force_limit_n) {
    hline(lim.force_limit_n, "#dc2626", `force limit ${lim.force_limit_n} N`);
    if (lim.trip_fraction) hline(lim.force_limit_n * lim.trip_fraction, "#d97706", `watchdog trip ${(lim.force_limit_n * lim.trip_fraction).toFixed(1)} N`);
  }
  ctx.restore();
}
function syncPlots() {
  // Redraw a plot only when the time window changed; the cursor is a line over it, moved alone.
  const key = S.view ? S.view.join(",") : "";
  if (S.view && S.sigRange && !(S.live && !S.zoomed && !S.meta.end) && (S.view[0] < S.sigRange[0] || S.view[1] > S.sigRange[1] ||
      S.view[1] - S.view[0] < (S.sigRange[1] - S.sigRange[0]) / 8)) {
    clearTimeout(S.sigTimer);
    S.sigTimer = setTimeout(buildPlots, 150);  // a window outside (or far inside) what was fetched
  }
  for (const p of S.plots) {
    if (S.view && p._viewKey !== key) { p._viewKey = key; p.setScale("x", { min: S.view[0], max: S.view[1] }); }
    let line = p.over.querySelector(".plot-cursor");
    if (!line) line = el("div", { class: "plot-cursor" }, p.over);
    const x = p.valToPos(S.t, "x");
    line.style.left = `${x}px`;
    line.style.display = x >= 0 && x <= p.over.clientWidth ? "block" : "none";
  }
}

// ------------------------------------------------------------------ transitions

let transTimer = null;
let lastTransitions = 0;
function scheduleTransitions() {
  clearTimeout(transTimer);
  const following = S.live && !S.meta.end && $("follow").checked;
  const wait = following ? Math.max(60, LIVE_TRANSITIONS_MS - (performance.now() - lastTransitions)) : S.playing ? 300 : 60;
  transTimer = setTimeout(() => { lastTransitions = performance.now(); loadTransitions(); }, wait);
}
async function loadTransitions() {
  const q = new URLSearchParams({ tick: S.tick, include: $("t-include").value, exclude: $("t-exclude").value,
    idle: $("t-idle").checked ? "1" : "0" });
  const d = await getJSON("/api/transitions?" + q);
  $("ntrans").textContent = `(${d.total} shown by the filter)`;
  const tb = $("transitions").querySelector("tbody");
  tb.replaceChildren();
  d.rows.forEach((r, i) => {
    const tr = el("tr", { class: (i >= d.cursor ? "future" : "") + (i === d.cursor ? " cursor-row" : ""), "data-tick": r.tick }, tb);
    el("td", {}, tr, r.tick); el("td", {}, tr, r.t.toFixed(3));
    const td = el("td", {}, tr); nodeLink(r.node, td);
    const a = el("td", {}, tr); el("span", { class: "status " + r.from }, a, r.from);
    const b = el("td", {}, tr); el("span", { class: "status " + r.to }, b, r.to);
    tr.addEventListener("click", (ev) => { if (!ev.target.closest("a")) { seek(r.tick); selectNode(r.node, true); } });
  });
  const cur = tb.children[Math.max(0, d.cursor - 1)];
  if (cur) { const w = $("transitions-panel"); w.scrollTop = cur.offsetTop - w.clientHeight / 2; }
}

// ------------------------------------------------------------------ stepping and play

function stepSkill(dir) {
  const b = S.boundaries;
  if (dir > 0) { const n = b.find((k) => k > S.tick); if (n !== undefined) seek(n); }
  else { const p = [...b].reverse().find((k) => k < S.tick); if (p !== undefined) seek(p); }
}
function stepFailure(dir) {
  const f = S.meta.failures;
  const k = dir > 0 ? f.findIndex((x) => x.tick > S.tick) : f.map((x) => x.tick < S.tick).lastIndexOf(true);
  if (k >= 0) gotoFailure(k);
}
function play() {
  S.playing = !S.playing;
  $("play").textContent = S.playing ? "❚❚" : "▶";
  S.lastFrame = performance.now(); S.playAcc = 0;
  if (S.playing) requestAnimationFrame(playFrame);
}
function playFrame(now) {
  if (!S.playing) return;
  const dt = (now - S.lastFrame) / 1000;
  S.lastFrame = now;
  S.playAcc += dt * +$("speed").value * (S.meta.tick_hz || 1000);
  if (S.playAcc >= 1 && !S.inflight) {
    const n = Math.floor(S.playAcc);
    S.playAcc -= n;
    if (S.tick + n >= S.meta.last_tick && !S.live) { seek(S.meta.last_tick); play(); return; }
    seek(S.tick + n);
  }
  requestAnimationFrame(playFrame);
}
function keys(ev) {
  if (ev.target.tagName === "INPUT" && ev.target.type !== "range" && ev.target.type !== "checkbox") return;
  let done = true;
  if (ev.key === "ArrowRight") { if (ev.shiftKey) stepSkill(1); else seek(S.tick + 1); }
  else if (ev.key === "ArrowLeft") { if (ev.shiftKey) stepSkill(-1); else seek(S.tick - 1); }
  else if (ev.key === "f") stepFailure(1);
  else if (ev.key === "F") stepFailure(-1);
  else if (ev.key === " ") play();
  else if (ev.key === "Home") seek(S.meta.first_tick);
  else if (ev.key === "End") seek(S.meta.last_tick);
  else done = false;
  if (done) { ev.preventDefault(); if (ev.key !== " ") stopFollowing(); }
}

// ------------------------------------------------------------------ live

// A live run is shown once a second (the newest tick), its outline and transitions fetched again
// every 3 s and its plots every 10 s: the page must not take the machine from the run it watches.
const LIVE_SHOW_MS = 1000, LIVE_META_MS = 3000, LIVE_PLOTS_MS = 10000, LIVE_TRANSITIONS_MS = 3000;
function followLive() {
  const es = new EventSource("/api/live");
  let latest = null, busy = false, lastPlots = performance.now();
  const show = async () => {
    if (busy || latest === null) return;
    busy = true;
    const d = latest;
    latest = null;
    try {
      S.meta.last_tick = d.tick; S.meta.last_t = d.t;
      $("scrubber").max = d.tick;
      if (d.end || performance.now() - S.lastMeta > LIVE_META_MS) await loadMeta();
      if (!S.zoomed) S.view = [S.meta.t0, Math.max(S.meta.last_t, S.meta.t0 + 1)];
      if (d.end || performance.now() - lastPlots > LIVE_PLOTS_MS) { lastPlots = performance.now(); await buildPlots(); }
      if ($("follow").checked) await seek(d.tick); else drawTimeline();
      if (d.end) { es.close(); outcome(); clearInterval(timer); }
    } finally {
      busy = false;
    }
  };
  const timer = setInterval(show, LIVE_SHOW_MS);
  es.onmessage = (ev) => {
    if (!S.meta) return;
    latest = JSON.parse(ev.data);
    if (latest.end) show();
  };
}

// ------------------------------------------------------------------ start

function wire() {
  $("scrubber").addEventListener("input", (ev) => { stopFollowing(); seek(+ev.target.value); });
  $("prev-tick").onclick = () => seek(S.tick - 1);
  $("next-tick").onclick = () => seek(S.tick + 1);
  $("prev-skill").onclick = () => stepSkill(-1);
  $("next-skill").onclick = () => stepSkill(1);
  $("prev-fail").onclick = () => stepFailure(-1);
  $("next-fail").onclick = () => stepFailure(1);
  $("play").onclick = play;
  $("expand-all").onclick = () => { S.folded.clear(); layoutTree(); };
  $("fold-idle").onclick = () => {
    for (const n of S.meta.nodes) if (KIDS[n.id].length && S.state.status[n.id] === "INVALID" && n.parent !== null) S.folded.add(n.id);
    layoutTree();
  };
  $("prev-frame").onclick = () => { const k = (S.frameShown ?? frameIndex()) - 1; if (k >= 0) seek(S.frames[k].tick); };
  $("next-frame").onclick = () => { const k = (S.frameShown ?? frameIndex()) + 1; if (k < S.frames.length) seek(S.frames[k].tick); };
  for (const id of ["t-include", "t-exclude"]) $(id).addEventListener("input", scheduleTransitions);
  $("t-idle").addEventListener("change", scheduleTransitions);
  document.addEventListener("keydown", keys);
  window.addEventListener("resize", () => { drawTimeline(); buildPlots(); });
  timelineEvents();
}
wire();
loadMeta().then(() => { document.body.dataset.ready = "1"; if (S.live) followLive(); });
