// The labelling page: runs table, run view (force trace, point cloud, labels, history), keyboard.
// Plain JavaScript, no build step. Times from the server are nanosecond strings (BigInt here).
"use strict";

const POLL_MS = 1500;  // how often the page asks whether labels changed elsewhere (?poll=0: never)
const CLASS_COLOURS = ["#7d8da1", "#b59a6a", "#e39b2d", "#d62f2f"];
const RESERVED_KEYS = new Set(["j", "k", "r", "v", "c", "x", "z", "?", "[", "]"]);

const state = {
  vocab: null,
  runs: [],            // rows of /api/runs
  order: [],           // run ids in displayed order (kept while labelling, re-sorted on filter change)
  current: null,       // run id
  label: null,         // current label of the current run
  history: [],
  trace: null,
  cloud: null,
  version: 0,          // latest label event id of the store seen
  own: new Set(),      // ids of events this page wrote
  keys: { terrain: {}, outcome: {} },
  busy: 0,
  writes: Promise.resolve(),
  drag: null,
};

const $ = (id) => document.getElementById(id);

function el(tag, attrs, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (k === "class") node.className = v;
    else if (k === "dataset") Object.assign(node.dataset, v);
    else if (k.startsWith("on")) node.addEventListener(k.slice(2), v);
    else node.setAttribute(k, v);
  }
  for (const c of children) node.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return node;
}

function svgEl(tag, attrs) {
  const node = document.createElementNS("http://www.w3.org/2000/svg", tag);
  for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, String(v));
  return node;
}

// -- server ------------------------------------------------------------------------------------

async function api(path, body) {
  const init = body === undefined ? {} : {
    method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body),
  };
  const resp = await fetch(path, init);
  const data = await resp.json().catch(() => ({ error: `HTTP ${resp.status}` }));
  if (!resp.ok) throw new Error(data.error || `HTTP ${resp.status}`);
  return data;
}

function requestId() {
  if (window.crypto && crypto.randomUUID) return crypto.randomUUID();
  return `${Date.now()}-${Math.random().toString(36).slice(2)}`;
}

// -- banner and status -------------------------------------------------------------------------

function banner(text, kind) {
  $("banner-text").textContent = text;
  $("banner").className = `banner ${kind || "info"}`;
}

function hideBanner() { $("banner").className = "banner hidden"; }

function status(text) { $("save-status").textContent = text; }

function describe(events) {
  return events.map((e) => `${e.field} ${show(e.previous)} → ${show(e.value)} (${e.author})`).join("; ");
}

function show(value) {
  if (value === null || value === undefined) return "–";
  if (Array.isArray(value)) return windowText(value);
  return String(value);
}

// -- runs table --------------------------------------------------------------------------------

function fillSelect(select, values) {
  const keep = select.value;
  select.replaceChildren(el("option", { value: "" }, "any"), el("option", { value: "-" }, "unset"));
  for (const v of values) select.append(el("option", { value: v }, v));
  select.value = [...select.options].some((o) => o.value === keep) ? keep : "";
}

function filters() {
  return {
    first: $("f-unlabelled-first").checked, terrain: $("f-terrain").value, rock: $("f-rock").value,
    outcome: $("f-outcome").value, health: $("f-health").value, text: $("f-text").value.trim().toLowerCase(),
  };
}

function matches(row, f) {
  const lab = row.label;
  const want = (sel, value) => !sel || (sel === "-" ? value === null : value === sel);
  return want(f.terrain, lab.terrain) && want(f.rock, lab.rock) && want(f.outcome, lab.outcome)
    && (!f.health || row.health === f.health)
    && (!f.text || row.name.toLowerCase().includes(f.text) || row.run_id.startsWith(f.text));
}

function sortRuns() {
  const f = filters();
  const rows = state.runs.filter((r) => matches(r, f));
  if (f.first) rows.sort((a, b) => Number(a.label.labelled) - Number(b.label.labelled));
  state.order = rows.map((r) => r.run_id);
}

function rowById(id) { return state.runs.find((r) => r.run_id === id); }

function renderRuns() {
  const body = $("runs").tBodies[0];
  body.replaceChildren();
  for (const id of state.order) {
    const r = rowById(id);
    if (!r) continue;
    const lab = r.label;
    const tr = el("tr", { dataset: { run: r.run_id }, class: [
      lab.labelled ? "labelled" : "unlabelled", r.run_id === state.current ? "current" : "",
      lab.valid === false ? "invalid" : ""].join(" ").trim() },
    el("td", { title: r.run_id, class: "name" }, ...breakable(r.stem)), el("td", {}, lab.terrain || ""),
    el("td", {}, lab.rock || ""), el("td", {}, lab.outcome || ""), el("td", {}, lab.valid === false ? "no" : ""),
    el("td", { class: `health-${r.health}` }, r.health));
    tr.addEventListener("click", () => selectRun(r.run_id));
    body.append(tr);
  }
  const p = progress();
  $("progress-text").textContent = `${p.labelled} of ${p.total} labelled`;
  $("progress").max = Math.max(p.total, 1);
  $("progress").value = p.labelled;
  $("runs-count").textContent = `${state.order.length} of ${state.runs.length} runs shown`;
  const cur = body.querySelector("tr.current");
  if (cur) cur.scrollIntoView({ block: "nearest" });
}

// A bag name that may wrap after its separators (sim_uphill_<wbr>rock0_<wbr>run000), so that a narrow
// runs pane still shows every column.
function breakable(name) {
  const out = [];
  for (const part of name.split(/(?<=[_\-.])/)) out.push(part, document.createElement("wbr"));
  return out.slice(0, -1);
}

function progress() {
  return { labelled: state.runs.filter((r) => r.label.labelled).length, total: state.runs.length };
}

async function loadRuns() {
  const data = await api("/api/runs");
  state.runs = data.runs;
  state.version = Math.max(state.version, data.version);
  $("store").textContent = data.store;
  const rocks = [...new Set(data.runs.map((r) => r.label.rock).filter(Boolean)), ...state.vocab.rocks];
  fillSelect($("f-rock"), [...new Set(rocks)].sort());
  $("rock-list").replaceChildren(...[...new Set(rocks)].sort().map((v) => el("option", { value: v })));
  fillSelect($("f-health"), [...new Set(data.runs.map((r) => r.health))].sort());
  return data;
}

// -- run view ----------------------------------------------------------------------------------

async function selectRun(id) {
  if (!id) return;
  state.current = id;
  state.trace = null;
  state.cloud = null;
  state.drag = null;
  drawTrace();  // "loading" until this run's trace arrives: no drag lands on the previous run's plot
  window.history.replaceState(null, "", `#run=${encodeURIComponent(id)}`);
  renderRuns();
  $("empty").classList.add("hidden");
  $("run").classList.remove("hidden");
  const row = rowById(id);
  $("run-title").textContent = row ? row.name : id;
  if (row) {  // the runs list already has the label: show it while the details load
    state.label = row.label;
    state.history = [];
    renderForm();
    renderHistory();
  }
  const detail = await api(`/api/runs/${encodeURIComponent(id)}`);
  if (state.current !== id) return;
  const r = detail.run;
  const dur = r.duration_s === null ? "?" : r.duration_s.toFixed(1);
  $("run-meta").textContent = `${r.run_id} · ${r.format} · ${dur} s · ${r.n_frames} frames · ${r.n_wrench} `
    + `wrench samples · health ${r.health}${r.warnings.length ? ` (${r.warnings.join("; ")})` : ""}`;
  $("run-export").textContent = detail.export_command;
  setLabel(detail.label, detail.history);
  hideBanner();
  const [trace, cloud] = await Promise.all([
    api(`/api/runs/${encodeURIComponent(id)}/trace`), api(`/api/runs/${encodeURIComponent(id)}/cloud`)]);
  if (state.current !== id) return;
  state.trace = trace;
  drawTrace();
  renderForm();  // window times in seconds now that the trace's time origin is known
  renderHistory();
  const pushes = trace.push_events.map((e) => `push ${e.event + 1}: peak ${e.f_max_n === null ? "?"
    : e.f_max_n.toFixed(1)} N${e.outcome_guess ? `, looks ${e.outcome_guess.replace("_", " ")}` : ""}`);
  $("trace-note").textContent = pushes.length ? `detected ${pushes.join("; ")}` : "no push detected (yet)";
  setCloud(cloud);
}

function setLabel(label, events) {
  state.label = label;
  state.history = events;
  const row = rowById(label.run_id);
  if (row) row.label = label;
  renderForm();
  renderHistory();
  renderRuns();
  if (state.trace) drawTrace();
}

function renderForm() {
  const lab = state.label;
  for (const field of ["terrain", "outcome"]) {
    for (const b of $(`${field}-buttons`).children) {
      b.classList.toggle("on", b.dataset.value === lab[field]);
      b.setAttribute("aria-pressed", String(b.dataset.value === lab[field]));
    }
  }
  if (document.activeElement !== $("rock")) $("rock").value = lab.rock || "";
  if (document.activeElement !== $("note")) $("note").value = lab.note || "";
  $("valid").checked = lab.valid !== false;
  $("window-text").textContent = lab.window ? windowText(lab.window) : "automatic";
}

function windowText(win) {
  if (!state.trace) return `${win[0]} – ${win[1]} ns`;
  const t0 = BigInt(state.trace.t0_ns);
  const s = (ns) => (Number(BigInt(ns) - t0) / 1e9).toFixed(3);
  return `${s(win[0])} – ${s(win[1])} s`;
}

function renderHistory() {
  const body = $("history").tBodies[0];
  body.replaceChildren();
  for (const e of [...state.history].reverse()) {
    const when = new Date(Number(BigInt(e.at_ns) / 1000000n)).toLocaleString();
    body.append(el("tr", { class: e.undoes ? "undo" : "" }, el("td", {}, e.id), el("td", {}, when),
      el("td", {}, e.author), el("td", {}, e.undoes ? `${e.field} (undo #${e.undoes})` : e.field),
      el("td", {}, show(e.previous)), el("td", {}, show(e.value))));
  }
}

// -- writing -----------------------------------------------------------------------------------
// Writes go one after another (a queue), each carrying the version of its run the page last saw, so
// the page never mistakes its own earlier write for someone else's.

function queue(task) {
  state.busy += 1;
  const run = state.writes.then(task).finally(() => { state.busy -= 1; });
  state.writes = run.catch(() => {});
  return run;
}

function labelOf(id) {
  const row = rowById(id);
  return row ? row.label : (state.label && state.label.run_id === id ? state.label : null);
}

function save(values, id = state.current) {
  if (!id) return Promise.resolve();
  status("saving…");
  return queue(async () => {
    const lab = labelOf(id);
    if (!lab) return;
    const changed = Object.fromEntries(Object.entries(values).filter(([k, v]) => !sameValue(lab[k], v)));
    if (!Object.keys(changed).length) { status("no change"); return; }
    try {
      const res = await api(`/api/runs/${encodeURIComponent(id)}/labels`,
        { set: changed, version: lab.version, request_id: requestId() });
      afterWrite(id, res);
    } catch (err) {
      status("not saved");
      banner(`Not saved: ${err.message}`, "error");
    }
  });
}

function sameValue(a, b) {
  if (Array.isArray(a) || Array.isArray(b)) return JSON.stringify(a) === JSON.stringify(b);
  return (a === undefined ? null : a) === (b === undefined ? null : b);
}

function undo(id = state.current) {
  if (!id) return Promise.resolve();
  return queue(async () => {
    const lab = labelOf(id);
    try {
      const res = await api(`/api/runs/${encodeURIComponent(id)}/undo`, { version: lab ? lab.version : null });
      afterWrite(id, res);
      status(`undone: ${describe(res.written)}`);
    } catch (err) {
      banner(`Nothing undone: ${err.message}`, "error");
    }
  });
}

function afterWrite(id, res) {
  for (const e of res.written) state.own.add(e.id);
  const row = rowById(id);
  if (row) row.label = res.label;
  if (state.current === id) setLabel(res.label, res.history);
  else renderRuns();
  status(res.written.length ? `saved ${res.written.map((e) => e.field).join(", ")}` : "no change");
  const foreign = res.stale.filter((e) => !state.own.has(e.id));
  if (foreign.length) {
    banner(`This run was changed elsewhere before your change: ${describe(foreign)}. Your change was saved `
      + "on top; both are in the history.", "warn");
  }
}

// -- polling: changes made elsewhere (another tab, the command line) ---------------------------

async function poll() {
  try {
    const { version } = await api("/api/version");
    if (version === state.version || state.busy) return;
    state.version = version;
    const before = state.label ? state.label.version : 0;
    await loadRuns();
    const row = rowById(state.current);
    if (row && state.label && row.label.version !== before) {
      const detail = await api(`/api/runs/${encodeURIComponent(state.current)}`);
      const foreign = detail.history.filter((e) => e.id > before && !state.own.has(e.id));
      setLabel(detail.label, detail.history);
      if (foreign.length) {
        banner(`This run was changed elsewhere: ${describe(foreign)}. The form now shows the current labels.`,
          "warn");
      }
    } else {
      renderRuns();
    }
  } catch (err) {
    banner(`Cannot reach the labelling server: ${err.message}`, "error");
  }
}

// -- axes ticks --------------------------------------------------------------------------------
// Nice numbers (1, 2, 2.5 or 5 times a power of ten) like matplotlib's MaxNLocator: force ticks at
// 0/5/10/15/20 N, not 0/5.5/11/16.5/22.

function niceStep(span, maxTicks) {
  const raw = Math.max(span, 1e-9) / Math.max(maxTicks - 1, 1);
  const mag = 10 ** Math.floor(Math.log10(raw));
  const f = raw / mag;
  return (f <= 1 ? 1 : f <= 2 ? 2 : f <= 2.5 ? 2.5 : f <= 5 ? 5 : 10) * mag;
}

// Ticks over [lo, hi]: every multiple of a nice step inside the range (outward: from the multiple at
// or below lo to the one at or above hi), with the step's number of decimals for the labels.
function niceTicks(lo, hi, maxTicks, outward, fixedStep) {
  const step = fixedStep || niceStep(hi - lo, maxTicks);
  const first = (outward ? Math.floor(lo / step + 1e-9) : Math.ceil(lo / step - 1e-9)) * step;
  const last = (outward ? Math.ceil(hi / step - 1e-9) : Math.floor(hi / step + 1e-9)) * step;
  let decimals = 0;
  while (decimals < 6 && Math.abs(step * 10 ** decimals - Math.round(step * 10 ** decimals)) > 1e-6) decimals += 1;
  const values = [];
  for (let v = first; v <= last + step * 1e-6; v += step) values.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  return { step, values, lo: first, hi: last, text: (v) => v.toFixed(decimals) };
}

// -- force trace -------------------------------------------------------------------------------

const PLOT = { w: 760, h: 220, left: 46, right: 14, top: 10, bottom: 28 };

function traceScales() {
  const t = state.trace;
  const tMax = Math.max(t.t_s.length ? t.t_s[t.t_s.length - 1] : 1, 1e-3);
  const fTicks = niceTicks(0, Math.max(...t.force_n.filter((f) => f !== null), 1), 6, true);
  const fMax = fTicks.hi;
  const x = (s) => PLOT.left + (s / tMax) * (PLOT.w - PLOT.left - PLOT.right);
  const y = (f) => PLOT.h - PLOT.bottom - (f / fMax) * (PLOT.h - PLOT.top - PLOT.bottom);
  const sOf = (px) => Math.min(Math.max((px - PLOT.left) / (PLOT.w - PLOT.left - PLOT.right), 0), 1) * tMax;
  return { x, y, sOf, tMax, fMax, fTicks, tTicks: niceTicks(0, tMax, 8, false) };
}

function drawTrace() {
  const svg = $("trace");
  const t = state.trace;
  svg.setAttribute("viewBox", `0 0 ${PLOT.w} ${PLOT.h}`);
  svg.replaceChildren();
  svg.dataset.run = t ? state.current : "";
  if (!t || !t.t_s.length) {
    const msg = svgEl("text", { x: PLOT.w / 2, y: PLOT.h / 2, "text-anchor": "middle", class: "axis" });
    msg.textContent = t ? "no wrench samples in this run" : "loading…";
    svg.append(msg);
    return;
  }
  const { x, y, fTicks, tTicks } = traceScales();
  const band = (s0, s1, cls) => svg.append(svgEl("rect", {
    x: x(Math.min(s0, s1)), y: PLOT.top, width: Math.abs(x(s1) - x(s0)), height: PLOT.h - PLOT.top - PLOT.bottom,
    class: cls }));
  for (const ev of t.push_events) {
    if (ev.onset_s !== null && ev.end_s !== null) band(ev.onset_s, ev.end_s, "detected");
  }
  const win = state.label && state.label.window;
  if (win) {
    const t0 = BigInt(t.t0_ns);
    band(Number(BigInt(win[0]) - t0) / 1e9, Number(BigInt(win[1]) - t0) / 1e9, "window");
  }
  if (state.drag) band(state.drag.s0, state.drag.s1, "dragging");
  const pts = t.t_s.map((s, i) => `${x(s).toFixed(1)},${y(t.force_n[i] || 0).toFixed(1)}`).join(" ");
  svg.append(svgEl("polyline", { points: pts, class: "force" }));
  for (const ev of t.push_events) {
    if (ev.onset_s !== null) {
      svg.append(svgEl("line", { x1: x(ev.onset_s), x2: x(ev.onset_s), y1: PLOT.top, y2: PLOT.h - PLOT.bottom,
        class: "onset" }));
    }
    if (ev.peak_s !== null && ev.f_max_n !== null) {
      svg.append(svgEl("circle", { cx: x(ev.peak_s), cy: y(ev.f_max_n), r: 4, class: "peak" }));
    }
  }
  // axes
  svg.append(svgEl("line", { x1: PLOT.left, x2: PLOT.w - PLOT.right, y1: PLOT.h - PLOT.bottom,
    y2: PLOT.h - PLOT.bottom, class: "axis-line" }));
  svg.append(svgEl("line", { x1: PLOT.left, x2: PLOT.left, y1: PLOT.top, y2: PLOT.h - PLOT.bottom,
    class: "axis-line" }));
  for (const s of tTicks.values) {
    svg.append(svgEl("line", { x1: x(s), x2: x(s), y1: PLOT.h - PLOT.bottom, y2: PLOT.h - PLOT.bottom + 4,
      class: "axis-line" }));
    const lab = svgEl("text", { x: x(s), y: PLOT.h - 10, "text-anchor": "middle", class: "axis time-tick" });
    lab.textContent = `${tTicks.text(s)} s`;
    svg.append(lab);
  }
  for (const f of fTicks.values) {
    svg.append(svgEl("line", { x1: PLOT.left - 4, x2: PLOT.left, y1: y(f), y2: y(f), class: "axis-line" }));
    const lab = svgEl("text", { x: PLOT.left - 6, y: y(f) + 4, "text-anchor": "end", class: "axis force-tick" });
    lab.textContent = fTicks.text(f);
    svg.append(lab);
  }
  const unit = svgEl("text", { x: 4, y: PLOT.top + 8, class: "axis" });
  unit.textContent = "N";
  svg.append(unit);
  svg.append(svgEl("rect", { x: PLOT.left, y: PLOT.top, width: PLOT.w - PLOT.left - PLOT.right,
    height: PLOT.h - PLOT.top - PLOT.bottom, class: "hit" }));
}

function plotSeconds(evt) {
  const svg = $("trace");
  const box = svg.getBoundingClientRect();
  const px = ((evt.clientX - box.left) / box.width) * PLOT.w;
  return traceScales().sOf(px);
}

function setupDrag() {
  const svg = $("trace");
  svg.addEventListener("pointerdown", (evt) => {
    if (!state.trace || !state.trace.t_s.length || evt.button !== 0) return;
    const s = plotSeconds(evt);
    state.drag = { s0: s, s1: s, x0: evt.clientX };
    svg.setPointerCapture(evt.pointerId);
    evt.preventDefault();
  });
  svg.addEventListener("pointermove", (evt) => {
    if (!state.drag) return;
    state.drag.s1 = plotSeconds(evt);
    drawTrace();
  });
  const finish = (evt) => {
    if (!state.drag) return;
    const d = state.drag;
    state.drag = null;
    drawTrace();
    if (Math.abs(evt.clientX - d.x0) < 4) return;  // a click, not a drag
    const t0 = BigInt(state.trace.t0_ns);
    const ns = (s) => String(t0 + BigInt(Math.round(s * 1e9)));
    save({ window: [ns(Math.min(d.s0, d.s1)), ns(Math.max(d.s0, d.s1))] });
  };
  svg.addEventListener("pointerup", finish);
  svg.addEventListener("pointercancel", () => { state.drag = null; drawTrace(); });
}

// -- point cloud -------------------------------------------------------------------------------

function setCloud(cloud) {
  state.cloud = cloud;
  const slider = $("frame");
  const frames = cloud.frames;
  slider.min = 0;
  slider.max = Math.max(frames.length - 1, 0);
  slider.value = Math.max(frames.indexOf(cloud.frame_index), 0);
  slider.disabled = frames.length < 2;
  $("frame-text").textContent = cloud.frame_index === null ? "–" : `${cloud.frame_index}`;
  $("cloud-frame").textContent = cloud.frame_index === null ? "no point cloud in this run"
    : `${cloud.points.length / 3} of ${cloud.n_points} points, frame ${cloud.frame_id || "?"}`
      + (cloud.frame_id !== cloud.source_frame_id ? ` (from ${cloud.source_frame_id})` : "");
  const body = $("target").tBodies[0];
  body.replaceChildren();
  if (cloud.target) {
    for (const [k, v] of Object.entries(cloud.target)) {
      if (k === "obstacle" || k === "is_target") continue;
      body.append(el("tr", {}, el("th", {}, k), el("td", {}, featureText(v))));
    }
  } else if (cloud.frame_index !== null) {
    body.append(el("tr", {}, el("td", {}, cloud.obstacles.length ? "no target obstacle in this frame"
      : "no perception features for this frame")));
  }
  drawCloud($("cloud-top"), 0, 1);
  drawCloud($("cloud-side"), 0, 2);
}

// A feature value: integers (n_points) as integers, other numbers to 4 significant digits.
function featureText(v) {
  if (typeof v !== "number") return show(v);
  return Number.isInteger(v) ? String(v) : v.toPrecision(4);
}

const CLOUD_MARGIN = { left: 46, right: 10, top: 10, bottom: 36 };
const AXIS_NAMES = ["x", "y", "z"];

// One view of the cloud: axes ``a`` (across) and ``b`` (up) at one scale (so shapes are true), with a
// grid, ticks in metres and the axis names. The ticks are also on the canvas's data-ticks-a/-b.
function drawCloud(canvas, a, b) {
  const ctx = canvas.getContext("2d");
  const w = canvas.width;
  const h = canvas.height;
  ctx.fillStyle = "#fbfbfa";
  ctx.fillRect(0, 0, w, h);
  const c = state.cloud;
  canvas.dataset.ticksA = "";
  canvas.dataset.ticksB = "";
  if (!c || !c.points.length) return;
  const p = c.points;
  let minA = Infinity; let maxA = -Infinity; let minB = Infinity; let maxB = -Infinity;
  for (let i = 0; i < p.length; i += 3) {
    minA = Math.min(minA, p[i + a]); maxA = Math.max(maxA, p[i + a]);
    minB = Math.min(minB, p[i + b]); maxB = Math.max(maxB, p[i + b]);
  }
  const m = CLOUD_MARGIN;
  const pw = w - m.left - m.right;
  const ph = h - m.top - m.bottom;
  const scale = Math.min(pw / Math.max(maxA - minA, 0.05), ph / Math.max(maxB - minB, 0.05));  // px per m
  const a0 = (minA + maxA) / 2 - pw / 2 / scale;
  const b0 = (minB + maxB) / 2 - ph / 2 / scale;
  const px = (v) => m.left + (v - a0) * scale;
  const py = (v) => m.top + ph - (v - b0) * scale;
  const step = niceStep(Math.max(pw, ph) / scale, 6);  // one step across and up: the grid is square
  const tA = niceTicks(a0, a0 + pw / scale, 6, false, step);
  const tB = niceTicks(b0, b0 + ph / scale, 6, false, step);
  ctx.strokeStyle = "#e4e7eb";
  ctx.lineWidth = 1;
  ctx.beginPath();
  for (const v of tA.values) {
    const x = Math.round(px(v)) + 0.5;
    ctx.moveTo(x, m.top); ctx.lineTo(x, m.top + ph);
  }
  for (const v of tB.values) {
    const y = Math.round(py(v)) + 0.5;
    ctx.moveTo(m.left, y); ctx.lineTo(m.left + pw, y);
  }
  ctx.stroke();
  const order = [...c.classes.keys()].sort((i, j) => c.classes[i] - c.classes[j]);  // target drawn last
  for (const i of order) {
    ctx.fillStyle = CLASS_COLOURS[c.classes[i]] || CLASS_COLOURS[0];
    const size = c.classes[i] === 3 ? 3 : 2;
    ctx.fillRect(px(p[3 * i + a]) - 1, py(p[3 * i + b]) - 1, size, size);
  }
  ctx.strokeStyle = "#667080";
  ctx.strokeRect(m.left + 0.5, m.top + 0.5, pw, ph);
  ctx.fillStyle = "#667080";
  ctx.font = "11px system-ui, sans-serif";
  ctx.textAlign = "center";
  ctx.textBaseline = "top";
  for (const v of tA.values) ctx.fillText(tA.text(v), px(v), m.top + ph + 3);
  ctx.textAlign = "right";
  ctx.textBaseline = "middle";
  for (const v of tB.values) ctx.fillText(tB.text(v), m.left - 4, py(v));
  ctx.textAlign = "center";
  ctx.textBaseline = "bottom";
  ctx.fillText(`${AXIS_NAMES[a]} (m)`, m.left + pw / 2, h - 2);
  ctx.save();
  ctx.translate(10, m.top + ph / 2);
  ctx.rotate(-Math.PI / 2);
  ctx.textBaseline = "middle";
  ctx.fillText(`${AXIS_NAMES[b]} (m)`, 0, 0);
  ctx.restore();
  canvas.dataset.ticksA = tA.values.map(tA.text).join(" ");
  canvas.dataset.ticksB = tB.values.map(tB.text).join(" ");
  canvas.setAttribute("aria-label", `${AXIS_NAMES[a]} from ${tA.text(tA.lo)} to ${tA.text(tA.hi)} m, `
    + `${AXIS_NAMES[b]} from ${tB.text(tB.lo)} to ${tB.text(tB.hi)} m, grid every ${tA.text(step)} m`);
}

async function stepFrame(delta) {
  const c = state.cloud;
  if (!c || c.frame_index === null) return;
  const i = c.frames.indexOf(c.frame_index) + delta;
  if (i < 0 || i >= c.frames.length) return;
  await showFrame(c.frames[i]);
}

async function showFrame(frame) {
  const id = state.current;
  const cloud = await api(`/api/runs/${encodeURIComponent(id)}/cloud?frame=${frame}`);
  if (state.current === id) setCloud(cloud);
}

// -- keyboard ----------------------------------------------------------------------------------

function assignKeys(values, taken) {
  const keys = {};
  for (const v of values) {
    const k = [...v.toLowerCase()].find((ch) => /[a-z]/.test(ch) && !taken.has(ch));
    if (k) { keys[k] = v; taken.add(k); }
  }
  return keys;
}

function step(delta) {
  const i = state.order.indexOf(state.current);
  const next = state.order[i < 0 ? 0 : i + delta];
  if (next) selectRun(next);
}

function onKey(evt) {
  const target = evt.target;
  const typing = (target instanceof HTMLInputElement && ["text", "search"].includes(target.type))
    || target instanceof HTMLTextAreaElement || target instanceof HTMLSelectElement;
  if (typing) {
    if (evt.key === "Escape") { renderForm(); target.blur(); }
    return;
  }
  if (evt.ctrlKey || evt.metaKey || evt.altKey) return;
  const key = evt.key;
  if (key === "?") { toggleHelp(); evt.preventDefault(); return; }
  if (key === "Escape") { toggleHelp(false); hideBanner(); return; }
  if (key === "j" || key === "ArrowDown") { step(1); evt.preventDefault(); return; }
  if (key === "k" || key === "ArrowUp") { step(-1); evt.preventDefault(); return; }
  if (!state.label) return;
  if (/^[1-9]$/.test(key) && state.vocab.terrain[Number(key) - 1]) {
    save({ terrain: state.vocab.terrain[Number(key) - 1] });
  } else if (state.keys.outcome[key]) {
    save({ outcome: state.keys.outcome[key] });
  } else if (key === "v") {
    save({ valid: state.label.valid === false });
  } else if (key === "x") {
    if (state.label.window) save({ window: null });
  } else if (key === "z") {
    undo();
  } else if (key === "r") {
    $("rock").focus(); $("rock").select();
  } else if (key === "c") {
    $("note").focus();
  } else if (key === "[") {
    stepFrame(-1);
  } else if (key === "]") {
    stepFrame(1);
  } else {
    return;
  }
  evt.preventDefault();
}

function saveText(field, input) {
  const value = input.value.trim() === "" ? null : input.value.trim();
  save({ [field]: value });
}

function toggleHelp(force) {
  const help = $("help");
  const open = force === undefined ? help.classList.contains("hidden") : force;
  help.classList.toggle("hidden", !open);
}

function helpRows() {
  const rows = [["j / ↓", "next run"], ["k / ↑", "previous run"]];
  state.vocab.terrain.slice(0, 9).forEach((t, i) => rows.push([String(i + 1), `terrain ${t}`]));
  for (const [k, v] of Object.entries(state.keys.outcome)) rows.push([k, `outcome ${v}`]);
  rows.push(["r", "rock (Enter saves)"], ["v", "toggle valid"], ["c", "note (Ctrl+Enter saves)"],
    ["x", "clear the push window"], ["z", "undo the last change of this run"], ["[ ]", "previous / next cloud frame"],
    ["?", "this help"], ["Esc", "close, leave a field"]);
  $("help-keys").tBodies[0].replaceChildren(...rows.map(([k, v]) => el("tr", {}, el("th", {}, el("kbd", {}, k)),
    el("td", {}, v))));
}

// -- start -------------------------------------------------------------------------------------

function buildChoices() {
  const terrain = $("terrain-buttons");
  state.vocab.terrain.forEach((t, i) => {
    terrain.append(el("button", { type: "button", dataset: { value: t }, onclick: () => save({ terrain: t }) },
      i < 9 ? el("kbd", {}, String(i + 1)) : "", ` ${t}`));
  });
  state.keys.outcome = assignKeys(state.vocab.outcome, new Set(RESERVED_KEYS));
  const keyOf = Object.fromEntries(Object.entries(state.keys.outcome).map(([k, v]) => [v, k]));
  const outcome = $("outcome-buttons");
  for (const o of state.vocab.outcome) {
    outcome.append(el("button", { type: "button", dataset: { value: o }, onclick: () => save({ outcome: o }) },
      keyOf[o] ? el("kbd", {}, keyOf[o]) : "", ` ${o.replace("_", " ")}`));
  }
  fillSelect($("f-terrain"), state.vocab.terrain);
  fillSelect($("f-outcome"), state.vocab.outcome);
  helpRows();
}

async function start() {
  state.vocab = await api("/api/vocabulary");
  buildChoices();
  await loadRuns();
  sortRuns();
  renderRuns();
  for (const id of ["f-unlabelled-first", "f-terrain", "f-rock", "f-outcome", "f-health", "f-text"]) {
    $(id).addEventListener(id === "f-text" ? "input" : "change", () => { sortRuns(); renderRuns(); });
  }
  document.addEventListener("keydown", onKey);
  $("rock").addEventListener("keydown", (evt) => {
    if (evt.key === "Enter") { evt.preventDefault(); saveText("rock", $("rock")); $("rock").blur(); }
  });
  $("rock").addEventListener("change", () => saveText("rock", $("rock")));
  $("note").addEventListener("keydown", (evt) => {
    if (evt.key === "Enter" && (evt.ctrlKey || evt.metaKey)) { evt.preventDefault(); $("note").blur(); }
  });
  $("note").addEventListener("blur", () => saveText("note", $("note")));
  $("valid").addEventListener("change", () => save({ valid: $("valid").checked }));
  $("window-clear").addEventListener("click", () => save({ window: null }));
  $("undo").addEventListener("click", undo);
  $("run-export-copy").addEventListener("click", () => {
    navigator.clipboard?.writeText($("run-export").textContent);
  });
  $("frame").addEventListener("change", () => {
    const c = state.cloud;
    if (c && c.frames.length) showFrame(c.frames[Number($("frame").value)]);
  });
  $("banner-close").addEventListener("click", hideBanner);
  $("help-button").addEventListener("click", () => toggleHelp());
  $("help-close").addEventListener("click", () => toggleHelp(false));
  setupDrag();
  const wanted = decodeURIComponent((location.hash.match(/run=([^&]+)/) || [])[1] || "");
  await selectRun(rowById(wanted) ? wanted : state.order[0]);
  if (new URLSearchParams(location.search).get("poll") !== "0") setInterval(poll, POLL_MS);
  document.body.dataset.ready = "true";
}

start().catch((err) => banner(`The page failed to start: ${err.message}`, "error"));
