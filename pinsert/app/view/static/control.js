/* pinsert view: breakpoints, stepping and fault injection on a live simulated run.
   Every request goes to /api/control, which the viewer forwards to the run's controller
   (pinsert/app/view/control.py). Loaded after view.js; uses its S, $, el, seek, loadMeta. */
"use strict";

const C = { status: null, version: -1, polling: false, shownTick: null };
const FAULT_PARAMS = {
  dropped_frames: '{"duration": 0.5}', black_frames: '{"duration": 0.5}', light_failure: '{"light": "front", "duration": 2}',
  force_noisy: '{"sensor": 1, "noise": 1.0, "duration": 1}', force_stuck: '{"sensor": 1, "duration": 1}',
  force_silent: '{"sensor": 1, "duration": 1}', axis_stall: '{"axis": "robot.y"}',
  pin_slip: '{"offset": 0.5}', pin_drop: "{}",
};

async function control(action, body) {
  const r = await fetch("/api/control/" + action, {
    method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body || {}),
  });
  const s = await r.json();
  $("ctl-error").textContent = s.error || "";
  showControl(s);
  return s;
}

function shortPath(p) {
  const parts = p.split("/");
  return parts.length > 3 ? "…/" + parts.slice(-3).join("/") : p;
}

function showControl(s) {
  C.status = s;
  const bar = $("control-bar");
  if (!s.available) {
    bar.hidden = !S.live;
    $("ctl-banner").className = "banner";
    $("ctl-banner").textContent = s.why || "";
    for (const b of bar.querySelectorAll("button, input, select")) b.disabled = true;
    return;
  }
  bar.hidden = false;
  const real = s.simulated === false;
  const paused = s.state === "paused";
  for (const b of bar.querySelectorAll("button, input, select")) b.disabled = real || s.state === "over";
  $("ctl-pause").hidden = paused; $("ctl-resume").hidden = !paused;
  for (const id of ["ctl-step-tick", "ctl-step-skill", "ctl-step-wire", "ctl-inject"]) if (!real) $(id).disabled = !paused;
  const banner = $("ctl-banner");
  if (real) {
    banner.className = "banner real";
    banner.textContent = s.why;
  } else if (paused) {
    const r = s.reason;
    const why = r.startsWith("step:") || r === "paused by the operator" ? r : "breakpoint: " + r;
    banner.className = "banner paused";
    banner.textContent = `paused at tick ${s.tick} (${why})`;
  } else {
    banner.className = "banner";
    banner.textContent = s.state === "running" ? (s.stepping ? `stepping (${s.stepping})…` : "running") : s.state;
  }
  const list = $("ctl-breakpoints");
  list.replaceChildren();
  for (const b of s.breakpoints) {
    const li = el("li", {}, list);
    const what = "t" in b ? `at cell time ${b.t} s${b.hit ? " (reached)" : ""}` : `when ${shortPath(b.path || String(b.node))} ${{ start: "starts", success: "succeeds", failure: "fails" }[b.on]}`;
    el("span", { title: b.path || "" }, li, what + " ");
    const x = el("button", { class: "ctl-remove", title: "remove this breakpoint" }, li, "×");
    x.onclick = () => control("breakpoints/remove", { id: b.id });
  }
  const acts = $("ctl-actions");
  acts.replaceChildren();
  for (const a of s.actions) el("li", {}, acts, `tick ${a.tick}: operator injected ${a.fault.kind} ${JSON.stringify(Object.fromEntries(Object.entries(a.fault).filter(([k]) => k !== "kind")))}`);
  if (S.selected !== null && S.meta) breakpointToggles();
  if (paused && C.shownTick !== s.tick) showPaused(s.tick);
  if (!paused) C.shownTick = null;
}

async function showPaused(tick) {
  C.shownTick = tick;
  $("follow").checked = false;  // the paused tick is shown; resuming follows the run again
  for (let i = 0; i < 40 && S.meta.last_tick < tick; i++) {  // the log is flushed at the pause: the viewer reads it within 0.25 s
    await loadMeta();
    if (S.meta.last_tick < tick) await new Promise((r) => setTimeout(r, 150));
  }
  $("scrubber").max = S.meta.last_tick;
  await seek(tick);
  document.body.dataset.pausedTick = String(S.tick);
}

async function pollControl() {
  if (C.polling) return;
  C.polling = true;
  try {
    const s = await getJSON("/api/control");
    showControl(s);
    if (s.available === false && !S.live) return;  // a recorded run: nothing to control
    if (s.state === "over" || s.available === false) return;
  } catch (e) {
    // the viewer went away: stop asking
    return;
  } finally {
    C.polling = false;
  }
  setTimeout(pollControl, C.status && C.status.state === "paused" ? 1000 : 400);
}

function breakpointToggles() {
  const box = $("details");
  const id = S.selected;
  let wrap = $("bp-toggles");
  if (!C.status || !C.status.available || C.status.simulated === false || C.status.state === "over") { if (wrap) wrap.remove(); return; }
  if (!wrap) wrap = el("div", { id: "bp-toggles", class: "bp-toggles" }, null);
  if (wrap.parentNode !== box || box.children[3] !== wrap) box.insertBefore(wrap, box.children[3] || null);
  wrap.replaceChildren();
  el("span", { class: "muted" }, wrap, "pause when it ");
  for (const on of ["start", "success", "failure"]) {
    const have = C.status.breakpoints.find((b) => b.node === id && b.on === on);
    const label = el("label", {}, wrap);
    const c = el("input", { type: "checkbox", "data-on": on, id: "bp-" + on }, label);
    c.checked = !!have;
    el("span", {}, label, { start: "starts", success: "succeeds", failure: "fails" }[on] + " ");
    c.onchange = () => (c.checked ? control("breakpoints/add", { node: id, on }) : control("breakpoints/remove", { id: have.id }));
  }
}

function controlKeys(ev) {
  if (!C.status || !C.status.available || ev.ctrlKey || ev.metaKey || ev.altKey) return;
  if (ev.target.tagName === "INPUT" && ev.target.type !== "range" && ev.target.type !== "checkbox") return;
  if (ev.target.tagName === "TEXTAREA" || ev.target.tagName === "SELECT") return;
  const paused = C.status.state === "paused";
  let done = true;
  if (ev.key === "p") control(paused ? "resume" : "pause");
  else if (ev.key === "n" && paused) control("step", { what: "tick" });
  else if (ev.key === "s" && paused) control("step", { what: "skill" });
  else if (ev.key === "w" && paused) control("step", { what: "wire" });
  else done = false;
  if (done) ev.preventDefault();
}

function wireControl() {
  $("ctl-pause").onclick = () => control("pause");
  $("ctl-resume").onclick = () => { $("follow").checked = true; control("resume"); };
  $("ctl-step-tick").onclick = () => control("step", { what: "tick" });
  $("ctl-step-skill").onclick = () => control("step", { what: "skill" });
  $("ctl-step-wire").onclick = () => control("step", { what: "wire" });
  $("ctl-time-add").onclick = () => control("breakpoints/add", { t: $("ctl-time").value });
  const kind = $("ctl-kind");
  for (const k of Object.keys(FAULT_PARAMS)) el("option", { value: k }, kind, k);
  kind.onchange = () => { $("ctl-params").value = FAULT_PARAMS[kind.value]; };
  kind.onchange();
  $("ctl-inject").onclick = () => {
    let params;
    try { params = JSON.parse($("ctl-params").value || "{}"); } catch (e) { $("ctl-error").textContent = "the parameters must be a JSON object"; return; }
    if (typeof params !== "object" || params === null || Array.isArray(params)) { $("ctl-error").textContent = "the parameters must be a JSON object"; return; }
    control("inject", { ...params, kind: kind.value });
  };
  document.addEventListener("keydown", controlKeys);
  const details = renderDetails;
  renderDetails = function () { details(); if (S.selected !== null) breakpointToggles(); };  // eslint-disable-line no-func-assign
}

wireControl();
(function startWhenReady() {
  if (document.body.dataset.ready === "1") { if (S.live) pollControl(); else $("control-bar").hidden = true; return; }
  setTimeout(startWhenReady, 200);
})();
