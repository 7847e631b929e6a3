// CrossLift studio page: draw strokes over the views, solve, look at the result.
//
// The strokes document (OUT/strokes.json, see crosslift/studio/strokes.py) is the truth: every
// change is sent to the server, which rasterizes it into OUT/views/VIEW_guidance.png. The canvases
// here only preview it: the same ops, drawn with the canvas' own lines.

import * as THREE from "three";
import { OrbitControls } from "/static/vendor/OrbitControls.js";

const TOKEN = takeToken();
const $ = (id) => document.getElementById(id);

// The token comes in the printed address once; the tab keeps it (sessionStorage, never a cookie:
// a browser would send that to every server on 127.0.0.1) and it leaves the address bar.
function takeToken() {
  const q = new URLSearchParams(location.search);
  const given = q.get("token");
  if (given) {
    sessionStorage.setItem("crosslift-studio-token", given);
    q.delete("token");
    const rest = q.toString();
    history.replaceState(null, "", location.pathname + (rest ? `?${rest}` : "") + location.hash);
  }
  return given || sessionStorage.getItem("crosslift-studio-token") || "";
}

// the address of a file for an <img> or a link, which cannot send the token as a header
const withToken = (url) => `${url}${url.includes("?") ? "&" : "?"}token=${encodeURIComponent(TOKEN)}`;

const app = {
  state: null,        // /api/state
  doc: null,          // the strokes document
  history: [],        // undo entries: arrays of view names whose last op they added
  redo: [],           // [[view, op], ...] entries undone
  tool: "pen",
  width: 3,
  show: "render",
  views: {},          // name -> {canvas, ctx, bg, info}
  baseImages: {},     // "prior/view" -> HTMLImageElement
  saveTimer: null,
  saving: Promise.resolve(),
};

// ------------------------------------------------------------------ server

async function api(method, path, body) {
  const res = await fetch(path, {
    method,
    headers: { "X-Studio-Token": TOKEN, "Content-Type": "application/json" },
    body: body === undefined ? undefined : JSON.stringify(body),
  });
  const data = await res.json().catch(() => ({}));
  if (!res.ok) throw new Error(data.error || `${method} ${path}: ${res.status}`);
  return data;
}

function setStatus(text, error = false) {
  $("status-text").textContent = text;
  $("status").classList.toggle("error", error);
}

function log(line) {
  const pre = $("log");
  pre.textContent += line + "\n";
  pre.scrollTop = pre.scrollHeight;
}

function scheduleSave() {
  document.body.dataset.dirty = "1";  // "0" once the server has the document (tests wait on it)
  markStale(true);
  clearTimeout(app.saveTimer);
  app.saveTimer = setTimeout(flushSave, 150);
}

function flushSave() {
  clearTimeout(app.saveTimer);
  app.saveTimer = null;
  const doc = JSON.parse(JSON.stringify(app.doc));
  app.saving = app.saving.then(() => api("PUT", "/api/strokes", doc)).then(
    (res) => {
      if (!app.saveTimer) {
        document.body.dataset.dirty = "0";
        markStale(res.stale);  // an undo back to the solved strokes is not stale
      }
      setStatus("saved");
      if (!app.saveTimer && res.stale && $("auto-solve").checked) autoSolve();
    },
    (e) => setStatus(e.message, true));
  return app.saving;
}

// ------------------------------------------------------------------ views

function buildViews() {
  const root = $("views");
  root.textContent = "";
  app.views = {};
  for (const info of app.state.views) {
    const card = document.createElement("div");
    card.className = "view";
    card.dataset.view = info.name;
    const head = document.createElement("div");
    head.className = "view-head";
    const title = document.createElement("strong");
    title.textContent = info.name;
    title.title = `${info.width}×${info.height} px; wheel: zoom, right or middle drag (or Space + drag): pan, double-click: fit`;
    const clear = document.createElement("button");
    clear.textContent = "Clear";
    clear.title = "clear this view (undoable)";
    clear.addEventListener("click", () => addOps([[info.name, { mode: "base", prior: null }]]));
    const big = document.createElement("button");
    big.textContent = "Enlarge";
    big.className = "enlarge";
    big.title = "draw on this view at full width (again: back to the grid)";
    big.addEventListener("click", () => enlarge(info.name));
    const look = document.createElement("button");
    look.textContent = "3D";
    look.title = "turn the 3D viewer to this view's camera";
    look.addEventListener("click", () => lookFrom(info.name));
    head.append(title, clear, big, look);
    const stage = document.createElement("div");
    stage.className = "stage";
    stage.style.aspectRatio = `${info.width} / ${info.height}`;
    const zoom = document.createElement("div");
    zoom.className = "zoom";
    const bg = document.createElement("img");
    bg.alt = `${info.name} view`;
    bg.draggable = false;
    const canvas = document.createElement("canvas");
    canvas.width = info.width;
    canvas.height = info.height;
    canvas.dataset.view = info.name;
    const dcanvas = document.createElement("canvas");  // the density painted on the view
    dcanvas.width = info.width;
    dcanvas.height = info.height;
    dcanvas.className = "density";
    zoom.append(bg, canvas, dcanvas);
    stage.append(zoom);
    card.append(head, stage);
    root.append(card);
    app.views[info.name] = { canvas, ctx: canvas.getContext("2d"), bg, info, card, stage, zoom,
      dcanvas, dctx: dcanvas.getContext("2d"), view: { s: 1, x: 0, y: 0 } };
    attachPen(canvas, info.name);
    attachZoom(stage, info.name);
  }
  updateBackgrounds();
}

function updateBackgrounds() {
  for (const info of app.state.views) {
    const v = app.views[info.name];
    if (!v) continue;
    v.info = info;
    const imgs = info.images;
    const pre = (app.preview || {})[info.name] || {};
    const url = withToken(pre[app.show] || imgs[app.show] || imgs.render);
    if (v.bg.getAttribute("src") !== url) v.bg.src = url;
    v.canvas.classList.toggle("hidden", !$("show-ink").checked || app.show === "guidance");
  }
}

// the running solve's field, before its quads: on the views (their field and kept directions)
// and in 3D (the hatching); the job's end replaces it by the result, or the last result
async function showPreview(ev) {
  app.preview = Object.assign(app.preview || {}, ev.views || {});
  updateBackgrounds();
  if (ev.quads) {
    // the quads, before their pictures and the report: shown at once
    try {
      await loadScene(true);
      document.body.dataset.quadsPreview = String(Number(document.body.dataset.quadsPreview || 0) + 1);
      document.body.dataset.quadsAt = String(performance.now());
    } catch (e) { /* the solve ended meanwhile: its result follows */ }
    setStatus(`quads ready in ${(ev.seconds || 0).toFixed(1)} s; pictures and report …`);
    return;
  }
  if (ev.field) {
    try {
      const data = await api("GET", "/api/scene?staging=1");
      if (data.field) showFieldPreview(data);
    } catch (e) { /* the solve ended meanwhile: its result follows */ }
  }
  document.body.dataset.preview = "1";
  document.body.dataset.previews = String(Number(document.body.dataset.previews || 0) + 1);
  if (ev.stage === "field") document.body.dataset.fieldAt = String(performance.now());
  setStatus(`field ready in ${(ev.seconds || 0).toFixed(1)} s (shown on the views and in 3D); quads …`);
}

// ------------------------------------------------------------------ zoom and pan of a view

function enlarge(name) {
  const v = app.views[name];
  const on = !v.card.classList.contains("big");
  for (const w of Object.values(app.views)) w.card.classList.remove("big");
  v.card.classList.toggle("big", on);
  if (on) v.card.scrollIntoView({ block: "nearest" });
}

function setTransform(name) {
  const v = app.views[name];
  v.zoom.style.transform = `translate(${v.view.x}px, ${v.view.y}px) scale(${v.view.s})`;
  v.card.dataset.zoom = v.view.s.toFixed(3);
}

function attachZoom(stage, name) {
  const v = app.views[name];
  stage.addEventListener("wheel", (ev) => {
    ev.preventDefault();
    const r = stage.getBoundingClientRect();
    const px = ev.clientX - r.left, py = ev.clientY - r.top;
    const s = Math.min(32, Math.max(1, v.view.s * Math.exp(-ev.deltaY * 0.0015)));
    // the point under the cursor stays there
    v.view.x = px - ((px - v.view.x) * s) / v.view.s;
    v.view.y = py - ((py - v.view.y) * s) / v.view.s;
    v.view.s = s;
    clampView(v, r);
    setTransform(name);
  }, { passive: false });
  let pan = null;
  stage.addEventListener("pointerdown", (ev) => {
    if (!(ev.button === 1 || ev.button === 2 || (ev.button === 0 && app.space))) return;
    ev.preventDefault();
    ev.stopPropagation();
    stage.setPointerCapture(ev.pointerId);
    pan = { x: ev.clientX - v.view.x, y: ev.clientY - v.view.y };
  }, { capture: true });
  stage.addEventListener("pointermove", (ev) => {
    if (!pan) return;
    v.view.x = ev.clientX - pan.x;
    v.view.y = ev.clientY - pan.y;
    clampView(v, stage.getBoundingClientRect());
    setTransform(name);
  });
  const stop = () => { pan = null; };
  stage.addEventListener("pointerup", stop);
  stage.addEventListener("pointercancel", stop);
  stage.addEventListener("contextmenu", (ev) => ev.preventDefault());
  stage.addEventListener("dblclick", () => { v.view = { s: 1, x: 0, y: 0 }; setTransform(name); });
}

// the zoomed view always covers its frame
function clampView(v, r) {
  v.view.x = Math.min(0, Math.max(r.width * (1 - v.view.s), v.view.x));
  v.view.y = Math.min(0, Math.max(r.height * (1 - v.view.s), v.view.y));
}

// pixel coordinates of the view (u column, v row, pixel centres at integers) of a pointer event
function toPixel(canvas, ev) {
  const r = canvas.getBoundingClientRect();
  return [((ev.clientX - r.left) / r.width) * canvas.width - 0.5,
          ((ev.clientY - r.top) / r.height) * canvas.height - 0.5];
}

function attachPen(canvas, view) {
  let op = null;
  canvas.addEventListener("pointerdown", (ev) => {
    if (ev.button !== 0 || app.space) return;
    canvas.setPointerCapture(ev.pointerId);
    if (app.tool === "density") {
      // a density stroke, four times the pen's width: it paints regions, not lines
      op = { width: Math.min(64, 4 * app.width), points: [toPixel(canvas, ev).map(round2)],
        factor: Number($("view-density-factor").value) };
      (app.densityDoc.views[view] = app.densityDoc.views[view] || []).push(op);
      redrawDensity(view);
      return;
    }
    op = { mode: app.tool, width: app.width, points: [toPixel(canvas, ev).map(round2)] };
    app.doc.views[view].push(op);  // drawn live; becomes an undo entry on pointerup
    redraw(view);
  });
  canvas.addEventListener("pointermove", (ev) => {
    if (!op) return;
    const p = toPixel(canvas, ev).map(round2);
    const q = op.points[op.points.length - 1];
    if (Math.hypot(p[0] - q[0], p[1] - q[1]) < 0.75) return;  // no sub-pixel clutter
    op.points.push(p);
    if (op.factor) drawDensityOp(app.views[view].dctx, { ...op, points: [q, p] });
    else drawOp(app.views[view].ctx, { ...op, points: [q, p] });  // only the new piece: long strokes stay fast
  });
  const end = () => {
    if (!op) return;
    if (op.factor) { op = null; saveDensity(); return; }
    op = null;
    app.history.push([view]);
    app.redo = [];
    scheduleSave();
    updateButtons();
  };
  canvas.addEventListener("pointerup", end);
  canvas.addEventListener("pointercancel", end);
}

const round2 = (x) => Math.round(x * 100) / 100;

function baseImage(prior, view) {
  const key = `${prior}/${view}`;
  if (!app.baseImages[key]) {
    const url = (app.state.bases[prior] || {})[view];
    if (!url) return null;
    const img = new Image();
    img.onload = () => redraw(view);
    img.src = withToken(url);
    app.baseImages[key] = img;
  }
  const img = app.baseImages[key];
  return img.complete && img.naturalWidth ? img : null;
}

function redraw(view) {
  const { canvas, ctx } = app.views[view];
  ctx.globalCompositeOperation = "source-over";
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  let since = [];  // the strokes since the last base: a base "under" them keeps them on top
  for (const op of app.doc.views[view]) {
    if (op.mode === "base") {
      ctx.globalCompositeOperation = "source-over";
      ctx.clearRect(0, 0, canvas.width, canvas.height);
      const img = op.prior && baseImage(op.prior, view);
      if (img) ctx.drawImage(img, 0, 0, canvas.width, canvas.height);
      if (op.under) since.forEach((s) => drawOp(ctx, s));
      else since = [];
      continue;
    }
    drawOp(ctx, op);
    since.push(op);
  }
}

// one painted op: a dot or a polyline of op.width, in colour, or cleared where erase
function paintOp(ctx, op, colour, erase) {
  ctx.globalCompositeOperation = erase ? "destination-out" : "source-over";
  ctx.strokeStyle = ctx.fillStyle = colour;
  ctx.lineWidth = op.width;
  ctx.lineCap = ctx.lineJoin = "round";
  const pts = op.points;
  ctx.beginPath();
  if (pts.length === 1) {
    ctx.arc(pts[0][0] + 0.5, pts[0][1] + 0.5, op.width / 2, 0, 2 * Math.PI);
    ctx.fill();
  } else {
    ctx.moveTo(pts[0][0] + 0.5, pts[0][1] + 0.5);
    for (const p of pts.slice(1)) ctx.lineTo(p[0] + 0.5, p[1] + 0.5);
    ctx.stroke();
  }
  ctx.globalCompositeOperation = "source-over";
}

// a pen or eraser op; the eraser restores the blank guidance, i.e. lets the render show through
function drawOp(ctx, op) { paintOp(ctx, op, "#141414", op.mode === "erase"); }

function redrawAll() { for (const v of Object.keys(app.views)) { redraw(v); redrawDensity(v); } }

// ------------------------------------------------------------------ density painted on the views

function drawDensityOp(ctx, op) {
  // red: more quads, blue: fewer; 1x paints the painting away
  paintOp(ctx, op, op.factor > 1 ? "rgba(220, 38, 38, 1)" : "rgba(37, 99, 235, 1)", op.factor === 1);
}

function redrawDensity(view) {
  const { dcanvas, dctx } = app.views[view];
  dctx.clearRect(0, 0, dcanvas.width, dcanvas.height);
  for (const op of (app.densityDoc.views[view] || [])) drawDensityOp(dctx, op);
}

async function saveDensity() {
  document.body.dataset.densitySaved = "0";
  try {
    const res = await api("PUT", "/api/density-views", app.densityDoc);
    document.body.dataset.density = String(res.vertices);
    setStatus(`density painted on the views: ${res.vertices} vertices; the next solves follow it`);
    markStale(true);
    if ($("auto-solve").checked) autoSolve();
  } catch (e) {
    setStatus(e.message, true);
  }
  document.body.dataset.densitySaved = "1";
}

// ------------------------------------------------------------------ edits, undo, redo

function addOps(pairs) {
  for (const [view, op] of pairs) app.doc.views[view].push(op);
  app.history.push(pairs.map(([v]) => v));
  app.redo = [];
  for (const [view] of pairs) redraw(view);
  scheduleSave();
  updateButtons();
}

function undo() {
  const entry = app.history.pop();
  if (!entry) return;
  app.redo.push(entry.map((v) => [v, app.doc.views[v].pop()]));  // a view twice: two of its ops
  entry.forEach(redraw);
  scheduleSave();
  updateButtons();
}

function redoOne() {
  const pairs = app.redo.pop();
  if (!pairs) return;
  for (const [v, op] of [...pairs].reverse()) app.doc.views[v].push(op);  // popped last first
  app.history.push(pairs.map(([v]) => v));
  pairs.forEach(([v]) => redraw(v));
  scheduleSave();
  updateButtons();
}

// undo entries of a document loaded from the server: one per op, except that the ops the server
// just added to many views (a prior's base ops, a stroke drawn in 3D) are one entry;
// ``counts`` is {view: ops added} (one each when only the views are known)
function rebuildHistory(groupViews, counts) {
  app.history = [];
  app.redo = [];
  const n = counts || Object.fromEntries((groupViews || []).map((v) => [v, 1]));
  const group = [];
  for (const [view, ops] of Object.entries(app.doc.views)) {
    const k = Math.min(n[view] || 0, ops.length);
    for (let i = 0; i < ops.length - k; i++) app.history.push([view]);
    for (let i = 0; i < k; i++) group.push(view);
  }
  if (group.length) app.history.push(group);
}

// the result on the right was solved from other strokes than those drawn now
function markStale(stale) {
  const has = !!(app.state && app.state.has_field);
  const on = has && stale;
  $("stale").hidden = !on;
  document.body.dataset.stale = on ? "1" : "0";
}

function updateButtons() {
  $("undo").disabled = app.history.length === 0;
  $("redo").disabled = app.redo.length === 0;
  const running = !!(app.state && app.state.job);
  $("solve").disabled = running;
  $("load-prior").disabled = running;
  $("cancel").disabled = !running;
}

// ------------------------------------------------------------------ state, events, solve

async function refresh() {
  app.state = await api("GET", "/api/state");
  $("mesh-name").textContent = `— ${app.state.mesh}`;
  $("command").textContent = app.state.command;
  const sel = $("prior");
  if (!sel.options.length) {
    sel.addEventListener("change", showPriorReason);
    initSolveOptions(app.state.solve_options || {});
  }
  renderPriors();
  markStale(app.state.stale || document.body.dataset.dirty === "1");
  renderMetrics();
  renderDownloads();
  updateBackgrounds();
  updateButtons();
}

// the "start from" menu: a prior that cannot run here is there, unavailable, with the reason
function renderPriors() {
  const sel = $("prior");
  const chosen = sel.value;
  sel.textContent = "";
  for (const p of app.state.priors) {
    const o = document.createElement("option");
    o.value = p.name;
    o.textContent = p.ready ? p.name : `${p.name} (unavailable)`;
    o.disabled = !p.ready;
    o.title = p.reason || "";
    sel.append(o);
  }
  if (chosen) sel.value = chosen;
  showPriorReason();
}

function showPriorReason() {
  const p = app.state.priors.find((x) => x.name === $("prior").value);
  $("prior-reason").textContent = p && !p.ready ? `unavailable: ${p.reason}` : "";
}

function initSolveOptions(o) {
  if (o.quads != null) $("opt-quads").value = o.quads;
  $("opt-symmetry").value = o.symmetry || "";
  $("opt-adaptive").value = o.adaptive || 0;
  $("opt-adaptive-out").textContent = String(o.adaptive || 0);
  if (o.sharp_edges != null) $("opt-sharp").value = o.sharp_edges;
  $("opt-adaptive").addEventListener("input", (e) => { $("opt-adaptive-out").textContent = e.target.value; });
}

// the quad controls as POST /api/solve's "options" (empty fields: the command line's values)
function solveOptions() {
  const q = $("opt-quads").value.trim(), sharp = $("opt-sharp").value.trim();
  return { quads: q === "" ? null : Math.round(Number(q)), symmetry: $("opt-symmetry").value || null,
    adaptive: Number($("opt-adaptive").value), sharp_edges: sharp === "" ? null : Number(sharp) };
}

async function reloadStrokes(groupViews, counts) {
  await refresh();
  app.doc = app.state.strokes;
  app.baseImages = {};
  rebuildHistory(groupViews, counts);
  redrawAll();
  updateButtons();
}

function listen() {
  const es = new EventSource(withToken(`/api/events?since=${app.state.last_event}`));
  es.onmessage = async (msg) => {
    const ev = JSON.parse(msg.data);
    if (ev.event === "start") {
      if (!app.state.job) { app.state.job = { kind: ev.kind, state: "running" }; updateButtons(); }
      setStatus(`${ev.kind}: ${ev.stage} …`);
      log(`${ev.stage} …`);
      $("progress").removeAttribute("value");
    } else if (ev.event === "done") {
      log(`${ev.stage}: ${ev.seconds.toFixed(2)} s${ev.info ? ` (${ev.info})` : ""}`);
    } else if (ev.event === "message") {
      log(ev.message);
    } else if (ev.event === "job") {
      if (ev.state === "running") {
        // this tab's or another's: either way Solve waits for it
        app.state.job = { kind: ev.kind, state: "running", pid: ev.pid };
        log(`— ${ev.kind} started (worker ${ev.pid})`);
        setStatus(`${ev.kind} running …`);
      } else {
        app.state.job = null;
        app.preview = null;
        document.body.dataset.preview = "0";
        $("progress").value = ev.state === "done" ? 1 : 0;
        const msg = ev.state === "done" ? `${ev.kind} done in ${ev.seconds.toFixed(1)} s`
          : `${ev.kind} ${ev.state}: ${ev.message || ""}`;
        log(`— ${msg}`);
        setStatus(msg + (ev.error ? ` — ${ev.error}` : ""), ev.state === "failed" || !!ev.error);
        await refresh();
        // a cancelled or failed solve left the last result as it was: the viewer keeps it
        // (a superseded one: the next solve's preview follows at once)
        if (ev.kind === "solve" && (ev.state === "done" || (viewer.previewing && ev.state !== "superseded"))) {
          await loadScene();
        }
      }
      updateButtons();
    } else if (ev.event === "guidance") {
      if (app.show === "guidance") await refresh();
    } else if (ev.event === "preview") {
      await showPreview(ev);
    } else if (ev.event === "density") {
      await loadScene();
    } else if (ev.event === "priors") {
      const p = app.state.priors.find((x) => x.name === ev.name);
      if (p) { p.ready = ev.ready; p.reason = ev.reason; renderPriors(); }
    } else if (ev.event === "strokes") {
      await reloadStrokes(ev.views, ev.ops);
      markStale(true);
    }
  };
}

async function solve() {
  await flushSave();
  try {
    await api("POST", "/api/solve", { options: solveOptions() });
    app.state.job = { kind: "solve" };
    updateButtons();
  } catch (e) {
    setStatus(e.message, true);
    log(`— ${e.message}`);
    await refresh();  // a job another tab started: show it running
  }
}

// "solve as I draw": a solve of the new strokes, stopping the one of older strokes (the worker
// keeps what it reuses); refused while a prior job runs (its end leaves the result stale)
async function autoSolve() {
  if (app.state.job && app.state.job.kind !== "solve") return;
  try {
    document.body.dataset.autoSolveAt = String(performance.now());
    await api("POST", "/api/solve", { options: solveOptions(), supersede: true });
    document.body.dataset.autoSolves = String(Number(document.body.dataset.autoSolves || 0) + 1);
  } catch (e) {
    log(`— ${e.message}`);
  }
}

async function cancel() {
  try { await api("POST", "/api/cancel", {}); } catch (e) { setStatus(e.message, true); }
}

async function loadPrior() {
  await flushSave();
  try {
    await api("POST", "/api/prior", { name: $("prior").value });
    app.state.job = { kind: "prior" };
    updateButtons();
  } catch (e) {
    setStatus(e.message, true);
    await refresh();
  }
}

// ------------------------------------------------------------------ metrics and downloads

const METRICS = [["faces", "quads"], ["sj_mean", "mean SJ"], ["sj_min", "min SJ"], ["iv_pct", "irregular vertices %"],
  ["pure_quad", "pure quad"], ["manifold", "manifold"], ["holes", "holes"]];

function renderMetrics() {
  const t = $("metrics");
  t.textContent = "";
  const m = app.state.metrics;
  if (!m) return;
  for (const [key, label] of METRICS) {
    if (!(key in m)) continue;
    const tr = t.insertRow();
    tr.insertCell().textContent = label;
    const v = m[key];
    tr.insertCell().textContent = typeof v === "number" && !Number.isInteger(v) ? v.toFixed(4) : String(v);
  }
}

function renderDownloads() {
  const d = $("downloads");
  d.textContent = "";
  for (const [name, url] of Object.entries(app.state.files)) {
    const a = document.createElement("a");
    a.href = withToken(name === "report.html" ? url : url + "&download=1");
    if (name === "report.html") { a.target = "_blank"; a.rel = "noreferrer"; }
    a.textContent = name;
    a.title = name === "report.html" ? "every picture, the diagnostics and the timings (a new tab)" : `download ${name}`;
    d.append(a);
  }
  const quads = app.state.files["quads.obj"] || app.state.files["quads_broken.obj"];
  if (quads) {
    for (const fmt of ["ply", "off", "glb"]) {  // the other formats 'crosslift quad -o' writes
      const a = document.createElement("a");
      a.href = withToken(`/api/download?format=${fmt}&v=${encodeURIComponent(quads.split("v=")[1] || "")}`);
      a.textContent = `quads.${fmt}`;
      a.title = `the quad mesh as ${fmt.toUpperCase()}${fmt === "glb" ? " (triangles: glTF has no quads)" : ""}`;
      d.append(a);
    }
  }
}

// ------------------------------------------------------------------ 3D viewer

const viewer = {};

function initViewer() {
  const canvas = $("viewer");
  viewer.renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
  viewer.renderer.setPixelRatio(window.devicePixelRatio || 1);
  viewer.scene = new THREE.Scene();
  viewer.scene.background = new THREE.Color(0xfafafa);
  viewer.camera = new THREE.PerspectiveCamera(35, 4 / 3, 0.01, 1000);
  viewer.controls = new OrbitControls(viewer.camera, canvas);
  viewer.controls.addEventListener("change", renderViewer);
  viewer.scene.add(new THREE.HemisphereLight(0xffffff, 0x666666, 2.2));
  const sun = new THREE.DirectionalLight(0xffffff, 1.5);
  viewer.camera.add(sun);
  sun.position.set(1, 2, 3);
  viewer.scene.add(viewer.camera);
  viewer.layers = {};
  for (const id of ["quads", "wire", "sj", "field", "sing"]) {
    $(`layer-${id}`).addEventListener("change", applyLayers);
  }
  new ResizeObserver(resizeViewer).observe($("viewer-wrap"));
  attachSurfacePen(canvas);
  resizeViewer();
}

// a round marker for the singularities (points are squares otherwise)
function discTexture() {
  if (!viewer.disc) {
    const c = document.createElement("canvas");
    c.width = c.height = 64;
    const ctx = c.getContext("2d");
    ctx.fillStyle = "#fff";
    ctx.beginPath();
    ctx.arc(32, 32, 30, 0, 2 * Math.PI);
    ctx.fill();
    viewer.disc = new THREE.CanvasTexture(c);
  }
  return viewer.disc;
}

// a stroke drawn on the 3D surface: its points go to the server, which adds it to every view
// that sees them (never through the surface), as one undo step
function attachSurfacePen(canvas) {
  const ray = new THREE.Raycaster();
  let pts = null;
  const hit = (ev) => {
    const target = viewer.layers.surface;
    if (!target) return null;
    const r = canvas.getBoundingClientRect();
    ray.setFromCamera(new THREE.Vector2(((ev.clientX - r.left) / r.width) * 2 - 1,
      -((ev.clientY - r.top) / r.height) * 2 + 1), viewer.camera);
    const h = ray.intersectObject(target, false)[0];
    return h ? h.point : null;
  };
  canvas.addEventListener("pointerdown", (ev) => {
    if (!(app.draw3d || app.densityBrush) || ev.button !== 0) return;
    const p = hit(ev);
    if (!p) return;
    ev.preventDefault();
    ev.stopImmediatePropagation();
    canvas.setPointerCapture(ev.pointerId);
    pts = [p.toArray()];
    showSurfaceStroke(pts);
  }, { capture: true });
  canvas.addEventListener("pointermove", (ev) => {
    if (!pts) return;
    ev.stopImmediatePropagation();
    const p = hit(ev);
    if (!p) return;
    const q = pts[pts.length - 1];
    if (Math.hypot(p.x - q[0], p.y - q[1], p.z - q[2]) < (viewer.edge || 0.01) * 0.25) return;
    pts.push(p.toArray());
    showSurfaceStroke(pts);
  }, { capture: true });
  const end = async (ev) => {
    if (!pts) return;
    ev.stopImmediatePropagation();
    const points = pts.map((p) => p.map((x) => Math.round(x * 1e5) / 1e5));
    pts = null;
    if (app.densityBrush) {
      await paintDensity(points);
      showSurfaceStroke([]);
      return;
    }
    try {
      await flushSave();
      const res = await api("POST", "/api/surface-stroke", { points, width: app.width });
      const views = Object.keys(res.views);
      setStatus(views.length ? `stroke added to ${views.join(", ")}` : "no view sees that stroke", !views.length);
    } catch (e) { setStatus(e.message, true); }
    showSurfaceStroke([]);
  };
  canvas.addEventListener("pointerup", end, { capture: true });
  canvas.addEventListener("pointercancel", end, { capture: true });
}

async function paintDensity(points) {
  try {
    const radius = 2.5 * (viewer.edge || 0.01);
    const res = await api("POST", "/api/density", { points, radius, factor: app.densityBrush });
    setStatus(`density ${app.densityBrush}× on ${res.vertices} vertices; Solve to follow it`);
  } catch (e) { setStatus(e.message, true); }
}

// the surface coloured by the painted density: red more quads, blue fewer, grey as painted 1x
function densityColor(d) {
  const t = Math.max(-1, Math.min(1, Math.log(d) / Math.log(4)));
  const grey = [0.85, 0.85, 0.85], hi = [0.86, 0.2, 0.15], lo = [0.2, 0.35, 0.85];
  const [a, b, u] = t >= 0 ? [grey, hi, t] : [grey, lo, -t];
  return a.map((x, i) => x + (b[i] - x) * u);
}

function showSurfaceStroke(pts) {
  if (viewer.stroke) viewer.scene.remove(viewer.stroke);
  viewer.stroke = null;
  if (pts.length > 1) {
    const g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.Float32BufferAttribute(pts.flat(), 3));
    viewer.stroke = new THREE.Line(g, new THREE.LineBasicMaterial({ color: 0x141414, depthTest: false }));
    viewer.scene.add(viewer.stroke);
  }
  renderViewer();
}

function resizeViewer() {
  const w = $("viewer-wrap").clientWidth, h = $("viewer-wrap").clientHeight;
  if (!w || !h) return;
  viewer.renderer.setSize(w, h, false);
  viewer.camera.aspect = w / h;
  viewer.camera.updateProjectionMatrix();
  renderViewer();
}

function renderViewer() { viewer.renderer.render(viewer.scene, viewer.camera); }

// SJ in [0.8, 1] from red through white to blue, like the report's quads_sj.png (coolwarm)
function sjColor(s) {
  const t = Math.min(1, Math.max(0, (s - 0.8) / 0.2));
  const lo = [0.71, 0.02, 0.15], mid = [0.87, 0.87, 0.87], hi = [0.23, 0.3, 0.75];
  const [a, b, u] = t < 0.5 ? [lo, mid, t * 2] : [mid, hi, (t - 0.5) * 2];
  return a.map((x, i) => x + (b[i] - x) * u);
}

function polygonMesh(V, faces, colorOf) {
  const pos = [], col = [];
  faces.forEach((f, k) => {
    const c = colorOf(k);
    for (let i = 1; i + 1 < f.length; i++) {
      for (const j of [f[0], f[i], f[i + 1]]) { pos.push(...V[j]); col.push(...c); }
    }
  });
  const g = new THREE.BufferGeometry();
  g.setAttribute("position", new THREE.Float32BufferAttribute(pos, 3));
  g.setAttribute("color", new THREE.Float32BufferAttribute(col, 3));
  g.computeVertexNormals();
  return g;
}

function edgeLines(V, faces) {
  const pos = [];
  for (const f of faces) {
    for (let i = 0; i < f.length; i++) pos.push(...V[f[i]], ...V[f[(i + 1) % f.length]]);
  }
  const g = new THREE.BufferGeometry();
  g.setAttribute("position", new THREE.Float32BufferAttribute(pos, 3));
  return g;
}

async function loadScene(staged = false) {
  const data = await api("GET", staged ? "/api/scene?staging=1" : "/api/scene");
  viewer.previewing = staged;
  if (data.field) viewer.edge = data.field.edge;
  for (const obj of Object.values(viewer.layers)) viewer.scene.remove(obj);
  viewer.layers = {};
  const material = (opts) => new THREE.MeshStandardMaterial({ vertexColors: true, side: THREE.DoubleSide,
    flatShading: true, roughness: 0.8, polygonOffset: true, polygonOffsetFactor: 1, polygonOffsetUnits: 1, ...opts });
  if (data.quads) {
    const { V, faces, sj } = data.quads;
    viewer.layers.quadsSJ = new THREE.Mesh(polygonMesh(V, faces, (k) => sjColor(sj[k])), material());
    viewer.layers.quadsGrey = new THREE.Mesh(polygonMesh(V, faces, () => [0.8, 0.8, 0.8]), material());
    viewer.layers.wire = new THREE.LineSegments(edgeLines(V, faces), new THREE.LineBasicMaterial({ color: 0x18181b }));
  }
  if (data.mesh) {
    const { V, F } = data.mesh;
    const dens = data.density;
    const color = dens ? (k) => densityColor((dens[F[k][0]] + dens[F[k][1]] + dens[F[k][2]]) / 3) : () => [0.85, 0.85, 0.85];
    viewer.layers.surface = new THREE.Mesh(polygonMesh(V, F, color), material());
  }
  document.body.dataset.density = String(data.density ? data.density.filter((d) => d !== 1).length : 0);
  $("density-info").textContent = data.density ? "painted density: the next solves follow it" : "";
  if (data.field) {
    const g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.Float32BufferAttribute(data.field.segments.flat(), 3));
    viewer.layers.field = new THREE.LineSegments(g, new THREE.LineBasicMaterial({ color: 0x1d4ed8 }));
    const sp = [], sc = [];
    for (const s of data.field.singularities) {
      sp.push(...s.p);
      sc.push(...(s.index > 0 ? [0.85, 0.1, 0.1] : [0.1, 0.3, 0.9]));
    }
    const sg = new THREE.BufferGeometry();
    sg.setAttribute("position", new THREE.Float32BufferAttribute(sp, 3));
    sg.setAttribute("color", new THREE.Float32BufferAttribute(sc, 3));
    // world-sized (they shrink as the camera backs off) and hidden behind the surface
    viewer.layers.sing = new THREE.Points(sg, new THREE.PointsMaterial({ size: 0.9 * (data.field.edge || 0.02),
      sizeAttenuation: true, vertexColors: true, depthTest: true, map: discTexture(), alphaTest: 0.5 }));
  }
  for (const obj of Object.values(viewer.layers)) viewer.scene.add(obj);
  const any = viewer.layers.quadsSJ || viewer.layers.surface;
  $("viewer-empty").style.display = any ? "none" : "";
  document.body.dataset.quads = data.quads ? "1" : "0";
  if (any && !viewer.framed) { frame(any); viewer.framed = true; }  // later loads keep the user's camera
  if (any && !data.field) {  // no field yet: a stroke's point spacing from the size of the surface
    viewer.edge = new THREE.Box3().setFromObject(any).getBoundingSphere(new THREE.Sphere()).radius / 50;
  }
  applyLayers();
}

// the 3D camera where a drawn view's camera is (its position, direction, up and field of view)
function lookFrom(name) {
  const v = app.views[name];
  if (!v || !v.info.camera) return;
  const c = v.info.camera;
  const pos = new THREE.Vector3(...c.position), fwd = new THREE.Vector3(...c.forward);
  const target = viewer.controls.target.clone();
  const d = Math.max(1e-6, target.clone().sub(pos).dot(fwd));
  viewer.camera.position.copy(pos);
  viewer.camera.up.set(...c.up);
  viewer.camera.fov = c.fov;
  viewer.camera.near = d / 100;
  viewer.camera.far = d * 10;
  viewer.camera.updateProjectionMatrix();
  viewer.controls.target.copy(pos.clone().add(fwd.multiplyScalar(d)));
  viewer.controls.update();
  document.body.dataset.camera = name;
  renderViewer();
}

function buildCameraButtons() {
  const root = $("cameras");
  root.textContent = "";
  const label = document.createElement("span");
  label.textContent = "look from";
  root.append(label);
  for (const info of app.state.views) {
    const b = document.createElement("button");
    b.textContent = info.name;
    b.dataset.view = info.name;
    b.title = `the 3D camera at the ${info.name} view's camera`;
    b.addEventListener("click", () => lookFrom(info.name));
    root.append(b);
  }
}

// the kept directions' colours: hue = 4 x the angle, so a cross and its quarter turn match
function drawDirectionLegend() {
  const c = $("legend-dir"), ctx = c.getContext("2d");
  const n = 9;
  for (let k = 0; k < n; k++) {
    const a = (k / (n - 1)) * (Math.PI / 2);
    ctx.strokeStyle = `hsl(${((4 * a) / (2 * Math.PI)) * 360 % 360}, 100%, 45%)`;
    ctx.lineWidth = 3;
    const x = 10 + k * 20, y = 11;
    ctx.beginPath();
    ctx.moveTo(x - 8 * Math.cos(a), y + 8 * Math.sin(a));
    ctx.lineTo(x + 8 * Math.cos(a), y - 8 * Math.sin(a));
    ctx.stroke();
  }
}

function showFieldPreview(data) {
  if (viewer.layers.field) viewer.scene.remove(viewer.layers.field);
  const g = new THREE.BufferGeometry();
  g.setAttribute("position", new THREE.Float32BufferAttribute(data.field.segments.flat(), 3));
  viewer.layers.field = new THREE.LineSegments(g, new THREE.LineBasicMaterial({ color: 0xea580c }));
  viewer.scene.add(viewer.layers.field);
  if (!viewer.layers.surface && data.mesh) {
    viewer.layers.surface = new THREE.Mesh(polygonMesh(data.mesh.V, data.mesh.F, () => [0.85, 0.85, 0.85]),
      new THREE.MeshStandardMaterial({ vertexColors: true, side: THREE.DoubleSide, flatShading: true,
        polygonOffset: true, polygonOffsetFactor: 1, polygonOffsetUnits: 1 }));
    viewer.scene.add(viewer.layers.surface);
    frame(viewer.layers.surface);
    $("viewer-empty").style.display = "none";
  }
  viewer.previewing = true;
  $("layer-field").checked = true;
  applyLayers();
}

function frame(obj) {
  const sphere = new THREE.Box3().setFromObject(obj).getBoundingSphere(new THREE.Sphere());
  const d = sphere.radius / Math.sin(THREE.MathUtils.degToRad(viewer.camera.fov / 2));
  viewer.camera.position.copy(sphere.center).add(new THREE.Vector3(0.6, 0.45, 1).normalize().multiplyScalar(d));
  viewer.camera.near = d / 100;
  viewer.camera.far = d * 10;
  viewer.camera.updateProjectionMatrix();
  viewer.controls.target.copy(sphere.center);
  viewer.controls.update();
}

function applyLayers() {
  const L = viewer.layers, on = (id) => $(`layer-${id}`).checked;
  const quads = on("quads") && !!L.quadsSJ && !app.densityBrush;  // the brush paints the surface
  if (L.quadsSJ) { L.quadsSJ.visible = quads && on("sj"); L.quadsGrey.visible = quads && !on("sj"); }
  if (L.wire) L.wire.visible = quads && on("wire");
  if (L.surface) L.surface.visible = !quads;
  if (L.field) L.field.visible = on("field");
  if (L.sing) L.sing.visible = on("sing");
  renderViewer();
}

// ------------------------------------------------------------------ start

function bindToolbar() {
  const setTool = (t) => {
    app.tool = t;
    $("tool-pen").classList.toggle("active", t === "pen");
    $("tool-erase").classList.toggle("active", t === "erase");
    $("tool-density").classList.toggle("active", t === "density");
  };
  $("tool-pen").addEventListener("click", () => setTool("pen"));
  $("tool-erase").addEventListener("click", () => setTool("erase"));
  $("tool-density").addEventListener("click", () => setTool("density"));
  // "solve as I draw" is remembered by the browser (on unless turned off)
  $("auto-solve").checked = localStorage.getItem("crosslift-auto-solve") !== "0";
  $("auto-solve").addEventListener("change", (e) => localStorage.setItem("crosslift-auto-solve", e.target.checked ? "1" : "0"));
  $("width").addEventListener("input", (e) => { app.width = Number(e.target.value); $("width-out").textContent = e.target.value; });
  $("undo").addEventListener("click", undo);
  $("redo").addEventListener("click", redoOne);
  $("solve").addEventListener("click", solve);
  $("cancel").addEventListener("click", cancel);
  $("load-prior").addEventListener("click", loadPrior);
  $("show").addEventListener("change", (e) => { app.show = e.target.value; updateBackgrounds(); });
  $("show-ink").addEventListener("change", updateBackgrounds);
  $("density-brush").addEventListener("change", (e) => {
    app.densityBrush = e.target.value ? Number(e.target.value) : 0;
    if (app.densityBrush && app.draw3d) $("draw3d").click();
    viewer.controls.enableRotate = !app.densityBrush && !app.draw3d;
    applyLayers();
  });
  $("density-clear").addEventListener("click", async () => {
    try {
      await api("POST", "/api/density", { points: null });
      app.densityDoc = { version: 1, views: {} };
      await api("PUT", "/api/density-views", app.densityDoc);
      redrawAll();
    } catch (e) { setStatus(e.message, true); }
  });
  $("draw3d").addEventListener("click", () => {
    app.draw3d = !app.draw3d;
    $("draw3d").classList.toggle("active", app.draw3d);
    viewer.controls.enableRotate = !app.draw3d && !app.densityBrush;  // left drag draws; right drag still pans
  });
  document.addEventListener("keyup", (e) => { if (e.key === " ") app.space = false; });
  document.addEventListener("keydown", (e) => {
    if (e.target.tagName === "INPUT" || e.target.tagName === "SELECT") return;
    if (e.key === " ") { app.space = true; e.preventDefault(); return; }
    if ((e.ctrlKey || e.metaKey) && e.key === "z") { e.preventDefault(); e.shiftKey ? redoOne() : undo(); }
    else if ((e.ctrlKey || e.metaKey) && e.key === "y") { e.preventDefault(); redoOne(); }
    else if (e.key === "p") setTool("pen");
    else if (e.key === "e") setTool("erase");
    else if (e.key === "d") setTool("density");
  });
}

async function start() {
  bindToolbar();
  initViewer();
  await refresh();
  app.doc = app.state.strokes;
  app.densityDoc = app.state.density_views || { version: 1, views: {} };
  buildViews();
  buildCameraButtons();
  drawDirectionLegend();
  showPriorReason();
  rebuildHistory();
  redrawAll();
  updateButtons();
  listen();
  await loadScene();  // the quads, or the input surface to look at and draw on
  setStatus(app.state.job ? `${app.state.job.kind} running …` : "ready: draw the edge flow, then Solve");
  markStale(app.state.stale);
  document.body.dataset.ready = "1";  // for tests and scripts
}

if (TOKEN) start().catch((e) => setStatus(e.message, true));
else setStatus("no token: open the address that 'crosslift studio' printed", true);
