// fishmocap editor page: source frame + captured features beside the retargeted model,
// a timeline, motion curves, and editing by dragging control points. Vanilla JS, offline.
"use strict";

const $ = (sel) => document.querySelector(sel);
const SVGNS = "http://www.w3.org/2000/svg";

const S = {
  info: null, motion: null, modelName: null, mesh: null, world: [1, 1], k: 1,
  frame: 0, nFrames: 0, verts: null, controls: {}, tracked: true,
  edits: [], canUndo: false, canRedo: false, editsVersion: 0,
  span: 5, follow: false, overlay: true, playing: false, drag: null,
  latencies: [], ready: false, error: null,
};
window.fishEditor = S;  // tests and the benchmark read the state from here

// -- helpers -------------------------------------------------------------------------------
function setStatus(text, cls = "") {
  const el = $("#status"); el.textContent = text; el.className = cls;
}
async function api(method, url, body) {
  // writes always say JSON (the editor refuses other content types: no cross-site "simple" requests)
  const opt = { method, headers: method === "GET" ? {} : { "Content-Type": "application/json" } };
  if (body !== undefined) opt.body = JSON.stringify(body);
  const r = await fetch(url, opt);
  const ctype = r.headers.get("Content-Type") || "";
  const data = ctype.includes("json") ? await r.json() : await r.blob();
  if (!r.ok) throw new Error((data && data.error) || `${method} ${url}: HTTP ${r.status}`);
  return data;
}
function fail(err) { S.error = String(err.message || err); setStatus(S.error, "error"); console.error(err); }
function el(tag, attrs = {}, parent = null) {
  const e = document.createElementNS(SVGNS, tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (parent) parent.appendChild(e);
  return e;
}
function groupOf(name) {
  if (name.startsWith("up_axis") || name.startsWith("low_axis")) return "axis";
  if (name.startsWith("jun_")) return "jun";
  if (name.endsWith("_fin")) return "fin";
  return "body";
}
function loadImage(url) {
  return new Promise((res, rej) => { const im = new Image(); im.onload = () => res(im); im.onerror = () => rej(new Error(`cannot load ${url}`)); im.src = url; });
}
// latest-wins request slot: while one request runs only the newest waiting one is kept
function latestWins(fn) {
  let running = false, pending = null;
  const run = async (args) => {
    running = true;
    try { await fn(...args); } catch (e) { fail(e); }
    running = false;
    if (pending) { const a = pending; pending = null; run(a); }
  };
  return (...args) => { if (running) pending = args; else run(args); };
}

// -- views ---------------------------------------------------------------------------------
const meshView = new MeshView($("#model-canvas"));
S.backend = meshView.backend;

function viewBoxSource() {
  const W = S.info.source.width, H = S.info.source.height;
  if (!S.follow || !S.tracked || !S.controls.center) return [0, 0, W, H];
  const bl = S.bodyLen || Math.max(W, H) / 3;
  let w = Math.min(W, bl * 2.6), h = w * H / W;
  const cx = S.controls.center[0] / S.k, cy = S.controls.center[1] / S.k;
  return [cx - w / 2, cy - h / 2, w, h];
}
function applyViews() {
  const [x, y, w, h] = viewBoxSource();
  $("#source-svg").setAttribute("viewBox", `${x} ${y} ${w} ${h}`);
  const k = S.k;
  $("#model-svg").setAttribute("viewBox", `${x * k} ${y * k} ${w * k} ${h * k}`);
  meshView.setView(x * k, y * k, w * k, h * k);
}
function drawModel() {
  applyViews();
  meshView.draw();
  drawModelHandles();
}

function keyedPoints(space) {
  return new Set(S.edits.filter((e) => e.frame === S.frame && e.space === space).map((e) => e.point));
}
function handleRadius(svg) {
  const vb = svg.viewBox.baseVal, r = svg.getBoundingClientRect();
  return 5 * (vb && r.width ? vb.width / r.width : 1);
}
function drawHandles(group, svg, points, space) {
  group.replaceChildren();
  if (!points) return;
  const r = handleRadius(svg), keyed = keyedPoints(space);
  for (const [name, p] of Object.entries(points)) {
    const c = el("circle", { cx: p[0], cy: p[1], r: name.includes("axis") ? r * 0.75 : r,
      class: `handle g-${groupOf(name)}${keyed.has(name) ? " keyed" : ""}`, "data-name": name }, group);
    el("title", {}, c).textContent = `${name} (${space === "model" ? "model" : "captured"})`;
  }
}
function drawModelHandles() {
  drawHandles($("#model-handles"), $("#model-svg"), S.tracked ? S.controls : null, "model");
  $("#untracked").hidden = S.tracked;
}
function drawSourceHandles() {
  const fr = S.motion && S.motion.frames[S.frame];
  drawHandles($("#source-handles"), $("#source-svg"), fr && fr.tracked ? fr.points : null, "capture");
}

// -- loading frames ------------------------------------------------------------------------
function showVertices(data) {
  meshView.setVertices(data.vertices, data.dims);
  S.verts = data.vertices; S.controls = data.controls; S.tracked = data.tracked;
  if (data.world_size) S.world = data.world_size;
  drawModel();
}
const fetchVertices = latestWins(async (frame) => {
  const data = await api("GET", `/api/vertices/${encodeURIComponent(S.modelName)}/${frame}`);
  if (frame !== S.frame || S.drag) return;  // superseded
  showVertices(data);
  S.shownFrame = frame;
  S.shownVersion = data.edits_version;
  document.body.dataset.shown = `${frame}:${data.edits_version}`;
  if (!S.playing) setStatus(`frame ${frame}`);
});

function frameUrl(i) { return `/api/frame/${i}.jpg?v=${S.editsVersion}${S.overlay ? "" : "&overlay=0"}`; }
let saveTimer = null;
function saveSession() {
  clearTimeout(saveTimer);
  saveTimer = setTimeout(() => api("PUT", "/api/session", { frame: S.frame, model: S.modelName, span: S.span, overlay: S.overlay }).catch(fail), 250);
}

function goto(frame, { save = true } = {}) {
  frame = Math.max(0, Math.min(S.nFrames - 1, frame | 0));
  S.frame = frame;
  document.body.dataset.frame = frame;
  $("#scrub").value = frame;
  $("#frame-label").textContent = `${frame} / ${S.nFrames - 1}`;
  $("#source-image").setAttribute("href", frameUrl(frame));
  drawSourceHandles();
  drawCursor();
  highlightEditRows();
  fetchVertices(frame);
  if (save) saveSession();
}

// -- dragging ------------------------------------------------------------------------------
function svgPoint(svg, ev) {
  const pt = svg.createSVGPoint(); pt.x = ev.clientX; pt.y = ev.clientY;
  return pt.matrixTransform(svg.getScreenCTM().inverse());
}
const sendPreview = latestWins(async (body, t0) => {
  const data = await api("POST", "/api/preview", body);
  if (!S.drag) return;
  const tData = performance.now();
  meshView.setVertices(data.vertices, data.dims);
  S.verts = data.vertices;
  applyViews();
  meshView.draw();
  const tDrawn = performance.now();
  // the drawn frame is presented with the next animation frame: time it at the one after
  requestAnimationFrame(() => requestAnimationFrame(() => {
    const rec = { data: tData - t0, drawn: tDrawn - t0, shown: performance.now() - t0 };
    S.latencies.push(rec); if (S.latencies.length > 2000) S.latencies.shift();
    S.lastLatency = rec.shown;
    setStatus(`dragging ${body.point}: ${rec.shown.toFixed(0)} ms`, "busy");
  }));
});

function startDrag(svg, space, ev) {
  const t = ev.target;
  if (!t.classList || !t.classList.contains("handle") || S.playing) return;
  ev.preventDefault();
  svg.setPointerCapture(ev.pointerId);
  t.classList.add("dragging");
  S.drag = { space, point: t.dataset.name, handle: t, svg, frame: S.frame, moved: false, pos: null };
}
function moveDrag(ev) {
  const d = S.drag; if (!d) return;
  const t0 = ev.timeStamp || performance.now();  // when the input event happened
  const p = svgPoint(d.svg, ev);
  d.pos = [p.x, p.y]; d.moved = true;
  d.handle.setAttribute("cx", p.x); d.handle.setAttribute("cy", p.y);
  sendPreview({ model: S.modelName, frame: d.frame, point: d.point, space: d.space, position: d.pos }, t0);
}
async function endDrag() {
  const d = S.drag; if (!d) return;
  d.handle.classList.remove("dragging");
  if (!d.moved) { S.drag = null; return; }
  try {
    setStatus(`saving edit of ${d.point}…`, "busy");
    const st = await api("POST", "/api/edits", { frame: d.frame, point: d.point, space: d.space,
      target: d.pos, span: S.span });
    S.drag = null;
    applyEdits(st);
    setStatus(`edit saved: ${d.point} at frame ${d.frame}`);
  } catch (e) { S.drag = null; fail(e); goto(S.frame, { save: false }); }
}
for (const [svgSel, space] of [["#model-svg", "model"], ["#source-svg", "capture"]]) {
  const svg = $(svgSel);
  svg.addEventListener("pointerdown", (ev) => startDrag(svg, space, ev));
  svg.addEventListener("pointermove", moveDrag);
  svg.addEventListener("pointerup", endDrag);
  svg.addEventListener("pointercancel", endDrag);
}

// -- edits ---------------------------------------------------------------------------------
async function refreshMotion() {
  S.motion = await api("GET", "/api/motion");
  drawPlots();
  drawSourceHandles();
}
function applyEdits(st) {
  const changed = st.version !== S.editsVersion;
  S.edits = st.edits; S.canUndo = st.can_undo; S.canRedo = st.can_redo; S.editsVersion = st.version;
  $("#undo").disabled = !S.canUndo; $("#redo").disabled = !S.canRedo;
  renderEditList(); drawMarks();
  if (changed) {
    $("#source-image").setAttribute("href", frameUrl(S.frame));
    refreshMotion().catch(fail);
    fetchVertices(S.frame);
  }
}
function renderEditList() {
  const tb = $("#edits tbody"); tb.replaceChildren();
  $("#edit-count").textContent = S.edits.length ? `(${S.edits.length})` : "(none yet)";
  for (const e of S.edits) {
    const tr = document.createElement("tr"); tr.dataset.id = e.id; tr.dataset.frame = e.frame;
    const td = (text, cls) => { const c = document.createElement("td"); c.textContent = text; if (cls) c.className = cls; tr.appendChild(c); return c; };
    td(e.id + 1);
    td(e.frame, "go").onclick = () => goto(e.frame);
    td(e.point); td(e.space === "capture" ? "captured" : "model");
    const inp = document.createElement("input"); inp.type = "number"; inp.min = 0; inp.value = e.span;
    inp.onchange = () => api("PUT", `/api/edits/${e.id}`, { span: Math.max(0, inp.value | 0) }).then(applyEdits).catch(fail);
    td("").appendChild(inp);
    const del = document.createElement("button"); del.textContent = "✕"; del.title = "delete this edit";
    del.className = "delete";
    del.onclick = () => api("DELETE", `/api/edits/${e.id}`).then(applyEdits).catch(fail);
    td("").appendChild(del);
    tb.appendChild(tr);
  }
  highlightEditRows();
}
function highlightEditRows() {
  for (const tr of document.querySelectorAll("#edits tbody tr")) tr.classList.toggle("current", +tr.dataset.frame === S.frame);
}
$("#undo").onclick = () => api("POST", "/api/undo").then(applyEdits).catch(fail);
$("#redo").onclick = () => api("POST", "/api/redo").then(applyEdits).catch(fail);
$("#span").onchange = () => { S.span = Math.max(0, $("#span").value | 0); $("#span").value = S.span; saveSession(); };
$("#overlay").onchange = () => { S.overlay = $("#overlay").checked; $("#source-image").setAttribute("href", frameUrl(S.frame)); saveSession(); };
$("#follow").onchange = () => { S.follow = $("#follow").checked; drawModel(); drawSourceHandles(); };

// -- timeline & playback -------------------------------------------------------------------
$("#scrub").addEventListener("input", () => goto(+$("#scrub").value));
$("#prev").onclick = () => goto(S.frame - 1);
$("#next").onclick = () => goto(S.frame + 1);
let playTimer = null;
function setPlaying(on) {
  S.playing = on; $("#play").textContent = on ? "❚❚" : "▶";
  clearInterval(playTimer);
  if (on) {
    const fps = Math.min(60, S.info.source.fps || 25);
    playTimer = setInterval(() => goto(S.frame + 1 >= S.nFrames ? 0 : S.frame + 1, { save: false }), 1000 / fps);
  } else saveSession();
}
$("#play").onclick = () => setPlaying(!S.playing);
document.addEventListener("keydown", (ev) => {
  if (ev.target.tagName === "INPUT" && ev.target.type !== "range") return;
  const mod = ev.ctrlKey || ev.metaKey;
  if (mod && ev.key.toLowerCase() === "z") { ev.preventDefault(); (ev.shiftKey ? $("#redo") : $("#undo")).click(); }
  else if (mod && ev.key.toLowerCase() === "y") { ev.preventDefault(); $("#redo").click(); }
  else if (ev.key === " ") { ev.preventDefault(); setPlaying(!S.playing); }
  else if (ev.key === "ArrowLeft" && ev.target.type !== "range") goto(S.frame - 1);
  else if (ev.key === "ArrowRight" && ev.target.type !== "range") goto(S.frame + 1);
});

function drawMarks() {
  const svg = $("#marks"), n = Math.max(1, S.nFrames - 1);
  svg.setAttribute("viewBox", `0 0 ${n} 1`); svg.replaceChildren();
  if (S.motion) S.motion.frames.forEach((f, i) => { if (!f.tracked) el("rect", { x: i - 0.5, y: 0, width: 1, height: 1, fill: "#5a2a2a" }, svg); });
  for (const e of S.edits) {
    el("rect", { x: e.frame - e.span, y: 0.35, width: 2 * e.span, height: 0.3, fill: "#ffb34755" }, svg);
    el("rect", { x: e.frame - n / 400, y: 0, width: n / 200, height: 1, fill: "#ffb347" }, svg);
  }
}

// -- curves --------------------------------------------------------------------------------
const PLOTS = [["tail_angle", "tail angle (°)", "#ff6b8b"], ["heading", "heading (°)", "#4fb3ff"], ["speed", "speed (px/s)", "#4fd1a5"]];
function drawPlots() {
  const svg = $("#plots"), W = 1000, rowH = 70, n = Math.max(1, S.nFrames - 1);
  svg.setAttribute("viewBox", `0 0 ${W} ${rowH * PLOTS.length}`);
  svg.replaceChildren();
  if (!S.motion) return;
  const c = S.motion.curves;
  for (const e of S.edits) el("rect", { x: (e.frame - e.span) / n * W, y: 0, width: Math.max(1, 2 * e.span / n * W), height: rowH * PLOTS.length, fill: "#ffb34722" }, svg);
  PLOTS.forEach(([key, label, color], row) => {
    const ys = c[key], vals = ys.filter((v) => v !== null);
    const y0 = row * rowH;
    el("line", { x1: 0, x2: W, y1: y0 + rowH - 0.5, y2: y0 + rowH - 0.5, stroke: "#2f3842" }, svg);
    el("text", { x: 6, y: y0 + 13 }, svg).textContent = label;
    if (!vals.length) return;
    let lo = Math.min(...vals), hi = Math.max(...vals);
    if (hi - lo < 1e-9) { lo -= 1; hi += 1; }
    const Y = (v) => y0 + 18 + (1 - (v - lo) / (hi - lo)) * (rowH - 24);
    let d = "", pen = false;
    ys.forEach((v, i) => { if (v === null) { pen = false; return; } d += `${pen ? "L" : "M"}${(i / n * W).toFixed(2)},${Y(v).toFixed(2)}`; pen = true; });
    el("path", { d, fill: "none", stroke: color, "stroke-width": 1.5, "vector-effect": "non-scaling-stroke", class: `curve curve-${key}` }, svg);
    el("text", { x: W - 6, y: y0 + 13, "text-anchor": "end" }, svg).textContent = `${lo.toFixed(1)} … ${hi.toFixed(1)}`;
  });
  el("line", { id: "cursor", x1: 0, x2: 0, y1: 0, y2: rowH * PLOTS.length, stroke: "#fff", "stroke-width": 1, "vector-effect": "non-scaling-stroke" }, svg);
  drawCursor();
}
function drawCursor() {
  const cur = $("#cursor"); if (!cur) return;
  const x = S.frame / Math.max(1, S.nFrames - 1) * 1000;
  cur.setAttribute("x1", x); cur.setAttribute("x2", x);
}
$("#plots").addEventListener("click", (ev) => {
  const r = $("#plots").getBoundingClientRect();
  goto(Math.round((ev.clientX - r.left) / r.width * (S.nFrames - 1)));
});

// -- models & export -----------------------------------------------------------------------
async function loadModel(name) {
  setStatus(`loading model ${name}…`, "busy");
  const mesh = await api("GET", `/api/model/${encodeURIComponent(name)}`);
  const img = mesh.textured ? await loadImage(`/api/model/${encodeURIComponent(name)}/texture.png`) : null;
  S.modelName = name; S.mesh = mesh;
  meshView.setMesh(mesh, img);
  goto(S.frame, { save: false });
}
$("#add-model").onchange = async () => {
  const file = $("#add-model").files[0]; if (!file) return;
  const name = file.name.replace(/\.[^.]*$/, "").replace(/[^A-Za-z0-9_.-]/g, "_").replace(/^[.]+/, "") || "model";
  setStatus(`building model ${name} from ${file.name}…`, "busy");
  try {
    const r = await fetch(`/api/models/${encodeURIComponent(name)}`, { method: "POST", body: file, headers: { "Content-Type": file.type || "application/octet-stream" } });
    const data = await r.json();
    if (!r.ok) throw new Error(data.error || `upload failed: HTTP ${r.status}`);
    S.info.models[name] = data;
    const o = document.createElement("option"); o.value = o.textContent = name; $("#model-select").appendChild(o);
    $("#model-select").value = name;
    await loadModel(name); saveSession();
    setStatus(`model ${name}: ${data.vertices} vertices`);
  } catch (e) { fail(e); }
  $("#add-model").value = "";
};
$("#model-select").onchange = () => { loadModel($("#model-select").value).then(saveSession).catch(fail); };
for (const b of document.querySelectorAll("button.export")) {
  b.onclick = async () => {
    const fmt = b.dataset.format;
    for (const x of document.querySelectorAll("button.export")) x.disabled = true;
    setStatus(`exporting ${fmt.toUpperCase()}… (whole animation)`, "busy");
    try {
      const r = await api("POST", "/api/export", { model: S.modelName, format: fmt });
      const p = $("#exports");
      const a = document.createElement("a"); a.href = r.url; a.textContent = r.file; a.download = r.file;
      p.replaceChildren(document.createTextNode("exported: "), a, document.createTextNode(` (${(r.bytes / 1024).toFixed(0)} kB)`));
      setStatus(`exported ${r.file}`);
    } catch (e) { fail(e); }
    for (const x of document.querySelectorAll("button.export")) x.disabled = false;
  };
}

// -- start ---------------------------------------------------------------------------------
async function start() {
  const info = await api("GET", "/api/project");
  S.info = info; S.nFrames = info.source.frame_count;
  $("#project-name").textContent = info.name;
  const W = info.source.width, H = info.source.height;
  for (const v of document.querySelectorAll(".view")) v.style.aspectRatio = `${W} / ${H}`;
  const img = $("#source-image"); img.setAttribute("width", W); img.setAttribute("height", H);
  $("#source-svg").setAttribute("viewBox", `0 0 ${W} ${H}`);
  $("#scrub").max = Math.max(0, S.nFrames - 1);
  const sel = $("#model-select");
  for (const name of Object.keys(info.models)) { const o = document.createElement("option"); o.value = o.textContent = name; sel.appendChild(o); }
  const sess = info.session;
  S.span = sess.span; $("#span").value = sess.span;
  S.overlay = sess.overlay !== false; $("#overlay").checked = S.overlay;
  S.frame = Math.min(sess.frame, S.nFrames - 1);
  const name = sess.model && info.models[sess.model] ? sess.model : Object.keys(info.models)[0];
  sel.value = name;
  const [st, motion] = await Promise.all([api("GET", "/api/edits"), api("GET", "/api/motion")]);
  S.motion = motion;
  const first = motion.frames.find((f) => f.tracked);
  if (first) {
    const p = first.points;
    S.bodyLen = Math.hypot(p.head[0] - p.tail[0], p.head[1] - p.tail[1]);
  }
  applyEdits(st);
  drawPlots();
  // world units are source px × k (Eq. 11); the first vertex fetch tells us the world size
  const v0 = await api("GET", `/api/vertices/${encodeURIComponent(name)}/${S.frame}`);
  S.world = v0.world_size; S.k = v0.world_size[0] / W;
  await loadModel(name);
  S.ready = true;
  document.body.dataset.ready = "1";
  setStatus(`ready — ${S.nFrames} frames, ${meshView.backend}`);
}
window.addEventListener("resize", () => { if (S.ready) { drawModel(); drawSourceHandles(); } });
start().catch(fail);
