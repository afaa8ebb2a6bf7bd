// The demo page: draws the frames of /api/stream on a canvas and sends camera, light and settings
// controls. No build step. Controls are merged client-side and sent at most once per animation frame;
// the server merges whatever arrives while a frame renders (latest wins).
"use strict";

const HEADER_BYTES = 20;
const PASS_COLOURS = {
  gbuffer: "#4e79a7", shadow: "#59a14f", direct: "#edc948", rsm: "#b07aa1", vpl: "#ff9da7",
  ism_splat: "#f28e2b", pullpush: "#e15759", indirect: "#76b7b2", blur: "#9c755f", compose: "#bab0ac",
  vpl_overlay: "#d37295", present: "#8cd17d", readback: "#666",
};

const canvas = document.getElementById("view");

// What each view's colours mean (renderer/passes/present.py maps buffers to [0, 1] this way).
const LEGENDS = {
  final: "final: direct + indirect radiance, W/(sr m²), with the exposure and tone map",
  direct: "direct light only (global illumination off)",
  indirect: "indirect light only: every bounce, from the VPLs",
  "gbuffer.position": "G-buffer position: RGB = x, y, z across the scene's box",
  "gbuffer.normal": "G-buffer normal: RGB = n × 0.5 + 0.5",
  "gbuffer.albedo": "G-buffer albedo, linear RGB",
  "gbuffer.depth": "distance from the eye: white near, black far",
  "shadow.depth": "shadow maps, one tile per light view (a point light has 6): distance from the light, white near, black far",
  "rsm.position": "RSM position, one tile per light view: RGB = x, y, z across the scene's box",
  "rsm.normal": "RSM normal: RGB = n × 0.5 + 0.5",
  "rsm.flux": "RSM reflected flux per texel, 1 = the brightest texel a light can give",
  "vpl.positions": "the VPLs as dots over the frame (later bounces too)",
  "ism.raw": "ISM atlas as splatted, one tile per VPL: depth white near, black far; dark red = holes",
  "ism.filled": "ISM atlas after pull-push: holes filled from coarser levels; dark red = tiles left empty",
  "ir.depth": "exact paraboloid shadow maps of the VPLs (method ir): white near, black far",
};

const $ = (id) => document.getElementById(id);
const STATS_KEPT = 100;  // recent stats messages, newest last (the tests read them)
const state = { socket: null, pending: {}, scheduled: false, frames: 0, lastStats: null, recentStats: [], drag: null,
  light: null, compare: null, split: 0.5, splitting: false, fitMaxSide: 512, sentSide: null };
window.ism = state;  // for the browser tests and the curious

function send(controls) {
  Object.assign(state.pending, controls);
  if (!state.scheduled) {
    state.scheduled = true;
    requestAnimationFrame(flush);
  }
}

function accumulate(key, delta) {
  const current = state.pending[key] || [0, 0];
  state.pending[key] = [current[0] + delta[0], current[1] + delta[1]];
  send({ interactive: true });
}

function flush() {
  state.scheduled = false;
  if (!state.socket || state.socket.readyState !== WebSocket.OPEN) return;
  if (Object.keys(state.pending).length === 0) return;
  state.socket.send(JSON.stringify(state.pending));
  if (!("pick" in state.pending && Object.keys(state.pending).length === 1)) state.sentAt = performance.now();
  mirrorToCompare(state.pending);
  state.pending = {};
}

// -- compare mode: a second stream with another method, drawn over the first behind a split --------
function mirrorToCompare(controls) {
  const other = state.compare;
  if (!other || other.socket.readyState !== WebSocket.OPEN) return;
  const mirrored = { ...controls };
  delete mirrored.method;  // the compared stream keeps its own method
  if (Object.keys(mirrored).length) other.socket.send(JSON.stringify(mirrored));
}

function openCompare(method) {
  closeCompare();
  const url = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/api/stream`;
  const socket = new WebSocket(url);
  socket.binaryType = "arraybuffer";
  const other = { socket, method, frames: 0, lastStats: null };
  socket.onmessage = async (event) => {
    if (typeof event.data !== "string") {
      await drawInto($("compare"), event.data);
      other.frames += 1;
      $("compare").dataset.frames = String(other.frames);
    } else {
      const message = JSON.parse(event.data);
      if (message.type === "stats") other.lastStats = message;
    }
  };
  socket.onopen = () => {
    // The same view as the primary stream, with the compared method.
    const current = state.lastStats ? state.lastStats.settings : {};
    const { scene, camera, light, ...fields } = current;
    delete fields.quality;
    socket.send(JSON.stringify({ ...(scene ? { scene } : {}), ...fields, method }));
    if (camera || light) socket.send(JSON.stringify({ camera, light }));
  };
  state.compare = other;
  showCompareLayer(true);
}

function closeCompare() {
  if (state.compare) state.compare.socket.close();
  state.compare = null;
}

function showCompareLayer(visible) {
  $("compare").hidden = !visible;
  $("split").hidden = !visible;
  setSplit(state.split);
}

function setSplit(fraction) {
  state.split = Math.min(Math.max(fraction, 0), 1);
  const percent = `${(100 * state.split).toFixed(1)}%`;
  $("compare").style.clipPath = `inset(0 0 0 ${percent})`;
  $("split").style.left = percent;
}

async function showErrorView() {
  // The false-colour error of the current view against its reference, from POST /api/compare.
  const settings = state.lastStats ? state.lastStats.settings : {};
  const body = currentRequest();
  const view = ["final", "direct", "indirect"].includes(body.view) ? body.view : "final";
  body.view = "final";
  body.samples = settings.max_samples || 1;
  $("errorbar").hidden = false;
  const reply = await fetch(`/api/compare?image=${view}`, {
    method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify(body),
  });
  if (!reply.ok) { showError(`error view: ${(await reply.json()).detail?.[0]?.msg || reply.status}`); return; }
  const bitmap = await createImageBitmap(await reply.blob());
  const target = $("compare");
  target.width = bitmap.width;
  target.height = bitmap.height;
  target.getContext("2d").drawImage(bitmap, 0, 0);
  target.dataset.errorView = "1";
  showCompareLayer(true);
}

function showError(message) {
  const box = $("error");
  box.textContent = message;
  box.hidden = false;
  clearTimeout(showError.timer);
  showError.timer = setTimeout(() => { box.hidden = true; }, 4000);
}

async function drawFrame(buffer) {
  const frameId = await drawInto(canvas, buffer);
  if (frameId === null) return;
  state.frameAt = performance.now();
  state.frames += 1;
  canvas.dataset.frameId = String(frameId);
  canvas.dataset.frames = String(state.frames);
}

async function drawInto(target, buffer) {
  const view = new DataView(buffer);
  const magic = String.fromCharCode(...new Uint8Array(buffer, 0, 4));
  if (magic !== "ISMF") return null;
  const frameId = view.getUint32(4, true);
  const width = view.getUint16(8, true);
  const height = view.getUint16(10, true);
  const blob = new Blob([new Uint8Array(buffer, HEADER_BYTES)], { type: "image/jpeg" });
  const bitmap = await createImageBitmap(blob);
  if (target.width !== width || target.height !== height) {
    target.width = width;
    target.height = height;
  }
  target.getContext("2d").drawImage(bitmap, 0, 0);
  bitmap.close();
  return frameId;
}

// -- shareable views: the URL's fragment holds the settings in force (scene, camera, lights, objects,
// every field); opening it sends them back, so the same frame renders again. --------------------------
function shareable(settings) {
  const { light, ...rest } = settings;  // lights holds every light
  return rest;
}

function sharedSettings() {
  if (!location.hash || location.hash.length < 3) return null;
  try { return JSON.parse(decodeURIComponent(location.hash.slice(1))); } catch { return null; }
}

function updateUrl(stats) {
  if (stats.preview) return;
  const hash = "#" + encodeURIComponent(JSON.stringify(shareable(stats.settings)));
  if (hash !== location.hash) history.replaceState(null, "", hash);
}

// The panel's controls from settings (a shared URL, a cancel's return to the last frame).
function syncControls(settings) {
  const set = (id, value) => { if (value !== undefined && value !== null) $(id).value = value; };
  if (settings.vpl_count) set("vpl_count", Math.round(Math.log2(settings.vpl_count)));
  if (settings.point_count) set("point_count", Math.log10(settings.point_count).toFixed(1));
  if (settings.points_per_ism) set("points_per_ism", Math.round(Math.log2(settings.points_per_ism)));
  if (settings.max_samples) set("max_samples", Math.round(Math.log2(settings.max_samples)));
  set("ism_size", settings.ism_size);
  const fits = $("resolution").value === "fit" && settings.width === frameSide();
  if (settings.width && !fits) {
    // A shared view keeps its size (the same frame bit for bit): a fixed choice, added if missing.
    const value = String(settings.width);
    if (![...$("resolution").options].some((o) => o.value === value)) $("resolution").add(new Option(`${value}²`, value));
    set("resolution", value);
  }
  set("method", settings.method);
  set("exposure", settings.exposure);
  set("quality", settings.quality);
  set("bounces", settings.bounces);
  if (settings.view) { set("viewmode", settings.view); $("gi").checked = settings.view !== "direct"; }
  if (settings.scene) set("scene", settings.scene);
  if (settings.lights) { state.lightSignature = null; syncLights(settings, true); }
  updateOutputs();
}

// "rendering… 1.2 s" and a cancel for any frame slower than about 300 ms.
setInterval(() => {
  const waiting = state.sentAt != null && (state.frameAt == null || state.frameAt < state.sentAt);
  const elapsed = waiting ? performance.now() - state.sentAt : 0;
  $("busy").hidden = elapsed < 300;
  if (elapsed >= 300) $("busy_text").textContent = `rendering… ${(elapsed / 1000).toFixed(1)} s`;
}, 100);

function showStats(stats) {
  state.lastStats = stats;
  state.recentStats.push(stats);
  if (state.recentStats.length > STATS_KEPT) state.recentStats.shift();
  const total = Object.values(stats.passes).reduce((a, b) => a + (b || 0), 0);
  const latency = stats.latency_ms == null ? "" : ` · input→frame ${stats.latency_ms.toFixed(0)} ms`;
  const kb = stats.bytes ? ` · ${(stats.bytes / 1024).toFixed(0)} KB` : "";
  $("fps").textContent = `${stats.fps.toFixed(1)} fps · ${stats.render_ms.toFixed(0)} ms · ${stats.width}x${stats.height}` +
    ` · ${stats.vpl_count} VPLs${stats.preview ? " · preview" : ""}${latency}${kb}`;
  drawFrameTimes();
  const bar = $("passbar");
  bar.replaceChildren();
  const legend = $("passlegend");
  legend.replaceChildren();
  for (const [name, ms] of Object.entries(stats.passes)) {
    if (!ms) continue;
    const span = document.createElement("span");
    span.style.width = `${(100 * ms) / Math.max(total, 1e-6)}%`;
    span.style.background = PASS_COLOURS[name] || "#999";
    span.title = `${name}: ${ms.toFixed(1)} ms`;
    bar.appendChild(span);
    const item = document.createElement("span");
    item.innerHTML = `<i style="background:${PASS_COLOURS[name] || "#999"}"></i>${name} ${ms.toFixed(1)}`;
    legend.appendChild(item);
  }
  $("credits").textContent = stats.credits ? `Scene: ${stats.credits}` : "";
  showProgress(stats);
  showMetrics(stats);
  $("legend").textContent = LEGENDS[stats.settings.view] || stats.settings.view;
  state.light = stats.settings.light;
  if (stats.settings.scene !== state.syncedScene) {  // a new scene starts with its own exposure (server-set)
    state.syncedScene = stats.settings.scene;
    $("exposure").value = stats.settings.exposure;
    updateOutputs();
  }
  updateUrl(stats);
  syncLights(stats.settings);
  syncObjects(stats.scene_objects, stats.settings.objects);
}

// A small graph of the recent frames' render times (previews lighter), scaled to the slowest shown.
function drawFrameTimes() {
  const graph = $("frametimes");
  const context = graph.getContext("2d");
  const recent = state.recentStats.slice(-graph.width / 2);
  const slowest = Math.max(...recent.map((s) => s.render_ms), 1);
  context.clearRect(0, 0, graph.width, graph.height);
  recent.forEach((s, i) => {
    const h = Math.max(1, (graph.height - 2) * s.render_ms / slowest);
    context.fillStyle = s.preview ? "#9cf8" : "#9cf";
    context.fillRect(i * 2, graph.height - h, 1.5, h);
  });
  context.fillStyle = "#aaa";
  context.font = "9px monospace";
  context.fillText(`${slowest.toFixed(0)} ms`, 2, 9);
}

function showProgress(stats) {
  const target = stats.settings.method === "reference" ? stats.settings.reference_spp : stats.max_samples;
  const unit = stats.settings.method === "reference" ? "spp" : "samples";
  const box = $("progress");
  box.hidden = stats.preview || !target || target <= 1;
  $("progress_text").textContent = `${stats.samples} / ${target} ${unit}`;
  $("progress_bar").style.width = `${Math.min(100, (100 * stats.samples) / Math.max(target, 1))}%`;
}

function showMetrics(stats) {
  const box = $("metrics");
  const m = stats.metrics;
  box.hidden = !m;
  if (m) {
    box.textContent = `vs Mitsuba ${stats.reference_spp} spp: rel RMSE ${m.rel_rmse.toFixed(3)} · 4x box ` +
      `${m.rel_rmse4.toFixed(3)} · mean ratio ${m.mean_ratio.toFixed(3)}`;
  }
}

function fillSelect(select, values, selected) {
  select.replaceChildren(...values.map((value) => {
    const option = document.createElement("option");
    option.value = option.textContent = value;
    option.selected = value === selected;
    return option;
  }));
}

function onHello(hello) {
  fillSelect($("scene"), hello.scenes.map((s) => s.name), hello.settings.scene);
  fillSelect($("viewmode"), hello.views, "final");
  $("device").textContent = `Renderer: ${hello.device.renderer || "?"}`;
  if (hello.limits?.fit_max_side) state.fitMaxSide = hello.limits.fit_max_side;
  sendFitSide();
  state.light = hello.settings.light;
  syncLights(hello.settings, true);
  syncObjects(hello.scene_objects, hello.settings.objects);
  if (hello.settings.max_samples) {  // the server's default accumulation
    $("max_samples").value = Math.round(Math.log2(hello.settings.max_samples));
    updateOutputs();
  }
}

// The light controls show the selected light of the settings in force; they are set from them when the
// scene, the selection, the number of lights or a light's type changed (not while the user moves one).
function lightSignature(settings) {
  const lights = settings.lights || [settings.light];
  return `${settings.scene}|${settings.light_index || 0}|${lights.map((l) => l.type).join(",")}`;
}

function syncLights(settings, force = false) {
  const signature = lightSignature(settings);
  if (!force && signature === state.lightSignature) return;
  state.lightSignature = signature;
  const lights = settings.lights || [settings.light];
  state.lights = lights;
  const index = settings.light_index || 0;
  fillSelect($("light_select"), lights.map((l, i) => `${i + 1}: ${l.type}`), `${index + 1}: ${lights[index].type}`);
  syncLightSliders(lights[index]);
}

function syncLightSliders(light) {
  const directional = light.type === "directional";
  const power = directional ? light.irradiance : light.intensity;
  $("light_type").value = light.type;
  $("intensity_label").textContent = directional ? "Irradiance (W/m²)" : "Intensity (W/sr)";
  $("intensity").value = Math.log10(Math.max(Math.max(...power), 1e-2));
  for (const element of document.querySelectorAll(".spot-only")) element.hidden = light.type !== "spot";
  if (light.type === "spot") {
    $("cutoff").value = light.cutoff_deg;
    $("beam").value = light.beam_deg;
  }
  $("light_remove").disabled = (state.lights || []).length <= 1;
  updateOutputs();
}

function syncObjects(names, objects) {
  if (!names) return;
  const key = names.join("|");
  if (key !== state.objectNames) {
    state.objectNames = key;
    fillSelect($("object_select"), names, names.includes("tall_block") ? "tall_block" : names[0]);
  }
  const transform = (objects || {})[$("object_select").value] || {};
  if (!state.turning) $("object_turn").value = (transform.rotate_deg || [0, 0, 0])[1];
  updateOutputs();
}

// A click on the frame selects the object under it (ray cast on the server) for the object controls.
function onPicked(message) {
  state.picked = message.object;
  if (!message.object) return;
  $("object_select").value = message.object;
  syncObjects(state.lastStats?.scene_objects, state.lastStats?.settings.objects);
  $("picked").textContent = `selected: ${message.object}`;
}

function connect() {
  const url = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/api/stream`;
  const socket = new WebSocket(url);
  socket.binaryType = "arraybuffer";
  socket.onmessage = (event) => {
    if (typeof event.data === "string") {
      const message = JSON.parse(event.data);
      if (message.type === "hello") onHello(message);
      else if (message.type === "stats") showStats(message);
      else if (message.type === "error") showError(message.message);
      else if (message.type === "picked") onPicked(message);
      else if (message.type === "cancelled") { state.sentAt = null; $("busy").hidden = true; syncControls(message.settings); }
    } else {
      drawFrame(event.data);
    }
  };
  socket.onopen = () => {
    $("fps").textContent = "connected";
    const shared = sharedSettings();
    if (shared) { send(shared); syncControls(shared); } else sendAllSettings();
  };
  socket.onclose = () => { $("fps").textContent = "disconnected: retrying…"; setTimeout(connect, 1500); };
  state.socket = socket;
}

// -- controls ----------------------------------------------------------------------------------------
const vplCount = () => 2 ** Number($("vpl_count").value);
const pointCount = () => Math.round(10 ** Number($("point_count").value) / 1000) * 1000;
const pointsPerIsm = () => Math.min(2 ** Number($("points_per_ism").value), pointCount());
const intensity = () => Number((10 ** Number($("intensity").value)).toPrecision(3));

function updateOutputs() {
  $("vpl_count_out").textContent = vplCount();
  $("point_count_out").textContent = pointCount().toLocaleString();
  $("points_per_ism_out").textContent = pointsPerIsm();
  $("intensity_out").textContent = intensity();
  $("cutoff_out").textContent = $("cutoff").value;
  $("beam_out").textContent = $("beam").value;
  $("exposure_out").textContent = $("exposure").value;
  $("quality_out").textContent = $("quality").value;
  $("max_samples_out").textContent = 2 ** Number($("max_samples").value);
  $("object_turn_out").textContent = $("object_turn").value;
}

// Each light slider sends only its own field (the rest of the light stays as it is), keeping the
// light's colour: its RGB is scaled to the slider's maximum component.
function intensityControls() {
  const light = state.light || { type: "spot", intensity: [1, 1, 1] };
  const key = light.type === "directional" ? "irradiance" : "intensity";
  const current = light[key] || [1, 1, 1];
  const peak = Math.max(...current, 1e-12);
  const target = intensity();
  return { light: { [key]: current.map((c) => Number((c * target / peak).toPrecision(4))) } };
}

function coneControls() {
  const cutoff = Number($("cutoff").value);
  const beam = Math.min(Number($("beam").value), cutoff);
  return { light: { cutoff_deg: cutoff, beam_deg: beam } };
}

// The frame's side: the chosen one, or with "Fit" the canvas's width in device pixels (a multiple of
// 16, at least 64) capped by the server's fit_max_side, so a phone and a HiDPI screen get sharp frames.
function frameSide() {
  const chosen = $("resolution").value;
  if (chosen !== "fit") return Number(chosen);
  const devicePixels = $("view").clientWidth * (window.devicePixelRatio || 1);
  return Math.max(64, Math.min(state.fitMaxSide, Math.round(devicePixels / 16) * 16));
}

function sendFitSide() {
  if ($("resolution").value !== "fit" || !state.socket) return;
  const side = frameSide();
  if (side === state.sentSide) return;
  state.sentSide = side;
  send({ width: side, height: side });
}

// On a phone the panel sits below the frame: its sections start folded but the first, so the frame and
// the actions stay in reach (each opens with a tap on its title).
if (window.matchMedia("(max-width: 760px)").matches) {
  for (const section of document.querySelectorAll("details.section")) section.open = section.id === "section_scene";
}

let resizeTimer = null;  // a window drag resizes many times: send the size it settles on
new ResizeObserver(() => { clearTimeout(resizeTimer); resizeTimer = setTimeout(sendFitSide, 200); })
  .observe($("view"));

function sendAllSettings() {
  const size = frameSide();
  state.sentSide = size;
  send({ vpl_count: vplCount(), point_count: pointCount(), points_per_ism: pointsPerIsm(),
    ism_size: Number($("ism_size").value),  // not the exposure: the scene's own applies
    quality: Number($("quality").value), width: size, height: size, method: $("method").value });
}

const bindings = {
  vpl_count: () => ({ vpl_count: vplCount() }),
  point_count: () => ({ point_count: pointCount(), points_per_ism: pointsPerIsm() }),
  points_per_ism: () => ({ points_per_ism: pointsPerIsm() }),
  ism_size: () => ({ ism_size: Number($("ism_size").value) }),
  intensity: intensityControls,
  cutoff: coneControls,
  beam: coneControls,
  light_type: () => ({ light: { type: $("light_type").value }, interactive: false }),
  light_select: () => ({ light_index: $("light_select").selectedIndex }),
  object_turn: () => ({ objects: { [$("object_select").value]: {
    ...((state.lastStats?.settings.objects || {})[$("object_select").value] || {}),
    rotate_deg: [0, Number($("object_turn").value), 0] } } }),
  exposure: () => ({ exposure: Number($("exposure").value) }),
  quality: () => ({ quality: Number($("quality").value) }),
  resolution: () => { state.sentSide = frameSide(); return { width: state.sentSide, height: state.sentSide }; },
  viewmode: () => ({ view: $("viewmode").value }),
  method: () => ({ method: $("method").value }),
  bounces: () => ({ bounces: Number($("bounces").value) }),
  max_samples: () => ({ max_samples: 2 ** Number($("max_samples").value) }),
  scene: () => ({ scene: $("scene").value }),
};
for (const [id, controls] of Object.entries(bindings)) {
  const element = $(id);
  element.addEventListener(element.tagName === "SELECT" ? "change" : "input", () => {
    updateOutputs();
    send(controls());
  });
}

canvas.addEventListener("contextmenu", (event) => event.preventDefault());
// Touch: one finger drags as the mouse does; two fingers pan (their midpoint) and pinch-zoom.
const touches = new Map();
function pinchState() {
  const [a, b] = [...touches.values()];
  return { distance: Math.hypot(a.x - b.x, a.y - b.y), x: (a.x + b.x) / 2, y: (a.y + b.y) / 2 };
}
canvas.addEventListener("pointerdown", (event) => {
  canvas.focus({ preventScroll: true });  // the keys act on the frame, not on the last select used
  if (event.pointerType === "touch") {
    touches.set(event.pointerId, { x: event.clientX, y: event.clientY });
    if (touches.size === 2) { state.drag = null; state.pinch = pinchState(); }
  }
  if (touches.size >= 2) { canvas.setPointerCapture(event.pointerId); return; }
  canvas.setPointerCapture(event.pointerId);
  const picked = $("drag_mode").value;
  const mode = event.altKey ? "move_light" : event.shiftKey ? "light"
    : (event.button === 2 || event.ctrlKey) ? "pan"
    : picked === "light" ? "move_light" : picked === "object" ? "move_object" : "orbit";
  state.drag = { mode, x: event.clientX, y: event.clientY, startX: event.clientX, startY: event.clientY };
  canvas.style.cursor = "grabbing";
});
canvas.addEventListener("pointermove", (event) => {
  if (touches.has(event.pointerId)) touches.set(event.pointerId, { x: event.clientX, y: event.clientY });
  if (touches.size === 2 && state.pinch) {
    const now = pinchState();
    const size = canvas.clientHeight || 512;
    accumulate("pan", [(now.x - state.pinch.x) / size, (now.y - state.pinch.y) / size]);
    if (now.distance > 0 && state.pinch.distance > 0) {
      state.pending.zoom = (state.pending.zoom || 1) * state.pinch.distance / now.distance;
    }
    state.pinch = now;
    return;
  }
  if (!state.drag) return;
  const dx = event.clientX - state.drag.x;
  const dy = event.clientY - state.drag.y;
  state.drag.x = event.clientX;
  state.drag.y = event.clientY;
  const size = canvas.clientHeight || 512;
  if (state.drag.mode === "orbit") accumulate("orbit", [dx * 0.4, dy * 0.4]);
  else if (state.drag.mode === "pan") accumulate("pan", [dx / size, dy / size]);
  else if (state.drag.mode === "move_light") accumulate("light_move", [dx / size, dy / size]);
  else if (state.drag.mode === "move_object") {
    state.pending.object = $("object_select").value;
    accumulate("object_move", [dx / size, dy / size]);
  }
  else accumulate("light_aim", [dx * 0.3, -dy * 0.3]);
});
const endDrag = (event) => {
  if (event && touches.delete(event.pointerId) && touches.size < 2 && state.pinch) {
    state.pinch = null;
    send({ interactive: false });
    return;
  }
  if (!state.drag) return;
  const box = canvas.getBoundingClientRect();
  if (event && event.type === "pointerup" && Math.hypot(event.clientX - state.drag.startX,
    event.clientY - state.drag.startY) < 3) {  // a click, not a drag: pick the object there
    send({ pick: [(event.clientX - box.left) / box.width, (event.clientY - box.top) / box.height] });
  }
  state.drag = null;
  canvas.style.cursor = "grab";
  send({ interactive: false });
};
canvas.addEventListener("pointerup", endDrag);
canvas.addEventListener("pointercancel", endDrag);
canvas.addEventListener("wheel", (event) => {
  event.preventDefault();
  // The wheel's delta, not its sign: a trackpad sends many small deltas, a wheel a few large ones
  // (deltaMode 1 counts lines). 100 pixels of delta zoom by e^0.1.
  const pixels = event.deltaY * (event.deltaMode === 1 ? 16 : event.deltaMode === 2 ? 400 : 1);
  const factor = Math.exp(Math.max(-1, Math.min(1, pixels / 1000)));
  state.pending.zoom = (state.pending.zoom || 1) * factor;
  send({ interactive: true });
  clearTimeout(state.wheelTimer);
  state.wheelTimer = setTimeout(() => send({ interactive: false }), 150);
}, { passive: false });

// The request of the current view, for the REST endpoints: the settings in force, every light.
function currentRequest() {
  const settings = state.lastStats ? state.lastStats.settings : {};
  const { quality, max_samples, light, light_index, lights, ...body } = settings;
  if (lights && lights.length > 1) body.lights = lights; else if (lights) body.light = lights[0];
  return body;
}

// A lossless PNG of the current view at full resolution with the samples the view has accumulated.
async function screenshot() {
  const body = { ...currentRequest(), format: "png",
    samples: Math.max(1, state.lastStats && !state.lastStats.preview ? state.lastStats.samples : 1) };
  $("screenshot").disabled = true;
  try {
    const reply = await fetch("/api/render", {
      method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify(body),
    });
    if (!reply.ok) { showError(`screenshot: ${(await reply.json()).detail?.[0]?.msg || reply.status}`); return; }
    const blob = await reply.blob();
    state.lastScreenshot = { size: blob.size, type: blob.type, samples: body.samples, width: body.width };
    const link = document.createElement("a");
    link.href = URL.createObjectURL(blob);
    link.download = `ism-${body.view || "final"}-${body.samples}spp-${Date.now()}.png`;
    link.click();
    setTimeout(() => URL.revokeObjectURL(link.href), 1000);
  } finally {
    $("screenshot").disabled = false;
  }
}
$("screenshot").addEventListener("click", screenshot);
$("cancel").addEventListener("click", () => send({ cancel: true }));
$("reset_view").addEventListener("click", () => send({ reset_view: true, interactive: false }));
$("gi").addEventListener("change", () => {
  const view = $("gi").checked ? "final" : "direct";
  $("viewmode").value = view;
  send({ view });
});
function toggleOverlay() {
  const overlay = $("overlay");
  overlay.hidden = !overlay.hidden;
  $("overlay_toggle").textContent = overlay.hidden ? "Show overlay" : "Hide overlay";
}
$("overlay_toggle").addEventListener("click", toggleOverlay);
$("help_toggle").addEventListener("click", () => { $("help").hidden = !$("help").hidden; });
document.addEventListener("keydown", (event) => {
  if (event.target.closest("input, select, textarea") || event.ctrlKey || event.metaKey || event.altKey) return;
  const orbitKeys = { ArrowLeft: [-5, 0], ArrowRight: [5, 0], ArrowUp: [0, -5], ArrowDown: [0, 5] };
  if (orbitKeys[event.key]) { accumulate("orbit", orbitKeys[event.key]); debounceInteractive(); }
  else if (event.key === "+" || event.key === "=") { state.pending.zoom = (state.pending.zoom || 1) * 0.9; send({ interactive: true }); debounceInteractive(); }
  else if (event.key === "-") { state.pending.zoom = (state.pending.zoom || 1) / 0.9; send({ interactive: true }); debounceInteractive(); }
  else if (event.key === "r" || event.key === "R") send({ reset_view: true, interactive: false });
  else if (event.key === "o" || event.key === "O") toggleOverlay();
  else if (event.key === "h" || event.key === "H" || event.key === "?") $("help").hidden = !$("help").hidden;
  else if (event.key === "g" || event.key === "G") { $("gi").checked = !$("gi").checked; $("gi").dispatchEvent(new Event("change")); }
  else if (event.key === "l" || event.key === "L") $("drag_mode").value = $("drag_mode").value === "light" ? "orbit" : "light";
  else return;
  event.preventDefault();
});
function debounceInteractive() {
  clearTimeout(state.keyTimer);
  state.keyTimer = setTimeout(() => send({ interactive: false }), 200);
}

$("compare_mode").addEventListener("change", () => {
  const mode = $("compare_mode").value;
  $("errorbar").hidden = true;
  $("compare").dataset.errorView = "";
  if (!mode) { closeCompare(); showCompareLayer(false); return; }
  if (mode === "error") { closeCompare(); showErrorView(); return; }
  openCompare(mode);
});
$("reference").addEventListener("click", () => send({ reference: true }));
$("light_add").addEventListener("click", () => {
  const lights = (state.lights || [state.light]).map((l) => ({ ...l }));
  if (lights.length >= 8) { showError("at most 8 lights"); return; }
  // A new point light where the selected light is (or above the scene's centre for a sun).
  const base = state.light && state.light.position ? state.light.position : null;
  lights.push(base ? { type: "point", position: base, intensity: state.light.intensity || [1, 1, 1] }
    : { type: "point" });
  state.lightSignature = null;
  send({ lights, light_index: lights.length - 1, interactive: false });
});
$("light_remove").addEventListener("click", () => {
  const lights = (state.lights || []).map((l) => ({ ...l }));
  if (lights.length <= 1) return;
  lights.splice($("light_select").selectedIndex, 1);
  state.lightSignature = null;
  send({ lights, light_index: 0, interactive: false });
});
$("object_turn").addEventListener("pointerdown", () => { state.turning = true; });
$("object_turn").addEventListener("pointerup", () => { state.turning = false; });
$("object_select").addEventListener("change", () => syncObjects(state.lastStats?.scene_objects, state.lastStats?.settings.objects));
$("object_reset").addEventListener("click", () => send({ objects: { [$("object_select").value]: {} }, interactive: false }));
$("split").addEventListener("pointerdown", (event) => {
  $("split").setPointerCapture(event.pointerId);
  state.splitting = true;
});
$("split").addEventListener("pointermove", (event) => {
  if (!state.splitting) return;
  const box = canvas.getBoundingClientRect();
  setSplit((event.clientX - box.left) / box.width);
});
$("split").addEventListener("pointerup", () => { state.splitting = false; });
state.split = 0.5;

updateOutputs();
connect();
