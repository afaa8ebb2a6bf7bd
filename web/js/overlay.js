// The overlay over the frame, kept small: one line of numbers (what the method renders with: VPLs or
// samples per pixel, and the frame's size when a path budget made it smaller), a thin per-pass bar,
// and behind ▸ the per-pass legend (in a fixed order) and the frame-time graph; the accumulation
// progress with its estimate and Stop, the "rendering… 1.2 s" notice with its Cancel, the error
// against the reference, the view's legend (top right), and the error box.
import { $ } from "./dom.js";
import { send } from "./send.js";
import { displayFields, methodOf, setting, state } from "./store.js";

// A colour per pass (a display choice of the page; a pass not listed is grey).
const PASS_COLOURS = {
  gbuffer: "#4e79a7", shadow: "#59a14f", direct: "#edc948", rsm: "#b07aa1", vpl: "#ff9da7",
  ism_splat: "#f28e2b", pullpush: "#e15759", indirect: "#76b7b2", blur: "#9c755f", compose: "#bab0ac",
  vpl_overlay: "#d37295", present: "#8cd17d", readback: "#666", near_bins: "#2f5f5c", near_field: "#a0e0da",
  bounce: "#c9a227", points: "#7f6a9e", ir_shadow: "#b5653a",
};
const SLOW_FRAME_MS = 300;  // controls unanswered this long show "rendering… 1.2 s" and a Cancel
const ERROR_SHOWN_MS = 12000;
const passOrder = [];  // every pass name in the order first seen: the legend keeps its order
let accumulating = null;  // { key, started, startSamples, at, samples, perSample } of the view accumulating
let progressShown = null;  // [stats, pathTraced] last shown: the clock goes on between its frames
let lastFull = null;  // the same of the last full-quality frame: what a Stop or Cancel holds
let stopping = false;  // Stop was pressed: the "cancelled" reply shows where the accumulation stopped
let stopped = false;  // the row says where it stopped (Resume), until the next frame
let stoppedAt = 0;  // when (performance.now())

export function setup() {
  // The elapsed time goes on between frames (a path-traced chunk can take a minute), not only at each.
  setInterval(() => { if (progressShown && !$("progress").hidden && !stopped) showProgress(...progressShown); }, 1000);
  $("overlay_toggle").addEventListener("click", toggleOverlay);
  $("overlay_more").addEventListener("click", () => {
    $("details").hidden = !$("details").hidden;
    $("overlay").classList.toggle("expanded", !$("details").hidden);
    $("overlay_more").textContent = $("details").hidden ? "▸" : "▾";
    $("overlay_more").setAttribute("aria-expanded", String(!$("details").hidden));
  });
  $("cancel").addEventListener("click", () => send({ cancel: true }));  // the server answers "cancelled"
  $("progress_stop").addEventListener("click", () => { stopping = true; send({ cancel: true }); });  // holds it
  $("progress_resume").addEventListener("click", () => {  // the stopped view goes on from its samples
    const [stats, pathTraced] = lastFull;
    if (accumulating) {  // the pause is no time spent: the elapsed time and the estimate leave it out
      const paused = performance.now() - stoppedAt;
      accumulating.started += paused;
      accumulating.at += paused;
    }
    send({ resume: true });
    showProgress(stats, pathTraced);  // the row as it goes on (Stop again), until the next frame
  });
  $("error_close").addEventListener("click", () => { $("error").hidden = true; });
  setInterval(showBusy, 100);
}

export const on = {
  hello(hello) {
    $("device").textContent = `Renderer: ${hello.device.renderer || "?"}`;
    stopping = false;  // a new stream: a Stop asked of the last one is not this one's
    lastFull = null;
  },
  stats: showStats,
  closed() {  // the samples start again on the next stream: no clock or estimate runs on while away
    $("busy").hidden = true;
    $("progress").hidden = true;
    progressShown = lastFull = accumulating = null;
    stopped = stopping = false;
  },
  cancelled() {  // a Stop, or a slow frame's Cancel, holds the view's accumulation: the row says where, with Resume
    $("busy").hidden = true;
    // The server goes back to the last full-quality frame (a drag's previews since are dropped).
    const last = lastFull && lastFull[0];
    const unfinished = last && last.max_samples > 1 && last.samples < last.max_samples;
    stopped = Boolean(lastFull) && (stopping || Boolean(unfinished));
    stopping = false;
    $("progress").hidden = !stopped;
    if (!stopped) return;
    const [stats, pathTraced] = lastFull;
    $("progress_text").textContent = `stopped at ${stats.samples} / ${stats.max_samples} ${pathTraced ? "spp" : "samples"}`;
    stoppedAt = performance.now();
    $("progress_stop").hidden = true;
    $("progress_resume").hidden = stats.samples >= stats.max_samples;  // nothing left to go on with
  },
};

export function showError(message) {
  $("error_text").textContent = message;
  $("error").hidden = false;
  clearTimeout(showError.timer);
  showError.timer = setTimeout(() => { $("error").hidden = true; }, ERROR_SHOWN_MS);
}

function toggleOverlay() {
  const hidden = !$("overlay").hidden;
  for (const id of ["overlay", "marks"]) $(id).hidden = hidden;
  $("unlit").classList.toggle("off", hidden);  // it sits with the jobs, and shows whenever stats say so
  $("overlay_toggle").textContent = hidden ? "Show overlay" : "Hide overlay";
}

// "rendering… 1.2 s" (or "loading Sibenik… 1.2 s") while controls sent have no answer, once that
// takes a while.
function showBusy() {
  const client = state.client;
  const waiting = client && client.waiting && client.waitingSince !== null;
  const elapsed = waiting ? performance.now() - client.waitingSince : 0;
  $("busy").hidden = elapsed < SLOW_FRAME_MS;
  if (elapsed < SLOW_FRAME_MS) return;
  const what = state.loading ? `loading ${state.loading}` : "rendering";
  $("busy_text").textContent = `${what}… ${(elapsed / 1000).toFixed(1)} s`;
}

function showStats(stats) {
  const { settings } = stats;
  if (stats.settings.scene && !stats.preview) state.loading = null;
  const pathTraced = methodOf(setting(settings, "method"))?.kind === "path_traced";
  const work = pathTraced ? `${stats.samples} spp` : `${stats.vpl_count} VPL${stats.vpl_count === 1 ? "" : "s"}`;
  const scaled = stats.width !== settings.width || stats.height !== settings.height;
  // A path-traced frame fitted to the path budget says so in a word (the line stays one line); the
  // size asked for is in its title.
  const size = scaled && !stats.preview ? `${stats.width}x${stats.height} (path budget)` : `${stats.width}x${stats.height}`;
  // Two different numbers, so both are named: the rate counts the last frames delivered (previews
  // among them) over the time spent waiting for them; the milliseconds are this frame's render alone.
  $("fps").textContent = `${stats.fps.toFixed(1)} fps · frame ${stats.render_ms.toFixed(0)} ms · ${size} · ` +
    `${work}${stats.preview ? " · preview" : ""}`;
  $("fps").title = ["fps: the last frames delivered (previews too) over the time spent waiting for them",
    `frame: this frame's render time${stats.preview ? " (a preview)" : ""}`,
    scaled && !stats.preview ? `${stats.width}x${stats.height} of the ${settings.width}x${settings.height} asked: ` +
      "as many paths as ISM_MAX_REFERENCE_PATHS allows" : "",
    stats.latency_ms == null ? "" : `input to frame ${stats.latency_ms.toFixed(0)} ms`,
    stats.bytes ? `${(stats.bytes / 1024).toFixed(0)} KB a frame` : ""].filter(Boolean).join(" · ");
  drawFrameTimes();
  showPasses(stats.passes);
  // The scene's notes (materials shown otherwise than their file has them) after its credits.
  $("credits").textContent = [stats.credits ? `Scene: ${stats.credits}` : "", ...(stats.scene_notes || [])]
    .filter(Boolean).join(" · ");
  showProgress(stats, pathTraced);
  showMetrics(stats, pathTraced);
  const legend = ((state.hello && state.hello.legends) || {})[setting(settings, "view")] || "";
  $("legend").textContent = legend;
  $("legend").title = legend;  // one line cut short: the whole of it on hover (and under ▸)
  $("legend").hidden = !legend;
  $("unlit").textContent = stats.unlit || "";  // a black frame with nothing lit: why (renderer/display.py)
  $("unlit").hidden = !stats.unlit;
}

// The per-pass bar (widths in proportion to the time) and its legend, in the order passes were first seen.
function showPasses(passes) {
  for (const name of Object.keys(passes)) if (!passOrder.includes(name)) passOrder.push(name);
  const total = Object.values(passes).reduce((a, b) => a + (b || 0), 0);
  const bar = $("passbar");
  const legend = $("passlegend");
  bar.replaceChildren();
  legend.replaceChildren();
  for (const name of passOrder) {
    const ms = passes[name];
    if (!ms) continue;
    const colour = PASS_COLOURS[name] || "#999";
    const span = document.createElement("span");
    span.style.width = `${(100 * ms) / Math.max(total, 1e-6)}%`;
    span.style.background = colour;
    span.title = `${name}: ${ms.toFixed(1)} ms`;
    bar.appendChild(span);
    const swatch = document.createElement("i");
    swatch.style.background = colour;
    const item = document.createElement("span");
    item.className = "pass";  // the swatch and its name wrap together (white-space: nowrap)
    item.append(swatch, `${name} ${ms.toFixed(1)}`);
    legend.appendChild(item);
  }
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

// "16 / 64 samples · 3.2 s, about 9 s left" while a still view accumulates (a path-traced method
// counts samples per pixel: "spp"); Stop keeps what it has.
function showProgress(stats, pathTraced) {
  stopped = false;
  $("progress_resume").hidden = true;
  const target = stats.max_samples;
  const box = $("progress");
  const done = stats.samples >= target;
  box.hidden = stats.preview || !target || target <= 1;
  $("progress_stop").hidden = done;
  const shown = Object.fromEntries(displayFields().map((name) => [name, 0]));  // no other accumulation
  const key = JSON.stringify({ ...stats.settings, max_samples: 0, quality: 0, ...shown });
  const now = performance.now();
  progressShown = [stats, pathTraced];
  if (!stats.preview) lastFull = progressShown;
  if (!accumulating || accumulating.key !== key || stats.samples < accumulating.startSamples) {
    accumulating = { key, started: now, startSamples: stats.samples, at: now, samples: stats.samples, perSample: 0 };
  }
  if (stats.samples > accumulating.samples) {
    // The time left from the last step's time per sample: the first step may have come from a cache
    // or a small first chunk (a reference said "about 7 s left" of 140).
    accumulating.perSample = (now - accumulating.at) / 1000 / (stats.samples - accumulating.samples);
    Object.assign(accumulating, { at: now, samples: stats.samples });
  }
  const elapsed = (now - accumulating.started) / 1000;
  let timing = "";
  if (!done && elapsed > 0.3) {
    timing = ` · ${elapsed.toFixed(1)} s`;
    const left = accumulating.perSample * (target - stats.samples) - (now - accumulating.at) / 1000;
    if (accumulating.perSample > 0) timing += left > 0 ? `, about ${Math.ceil(left)} s left` : ", finishing";
  }
  const unit = pathTraced ? "spp" : "samples";
  // A target lowered below what is accumulated keeps the samples: say so, not "21 / 4".
  $("progress_text").textContent = stats.samples > target ? `${stats.samples} ${unit} (kept; ${target} asked)`
    : `${stats.samples} / ${target} ${unit}${timing}`;
  $("progress_bar").style.width = `${Math.min(100, (100 * stats.samples) / Math.max(target, 1))}%`;
}

function showMetrics(stats, pathTraced) {
  const box = $("metrics");
  const m = stats.metrics;
  const hint = state.measuredScene === stats.settings.scene && state.measuringScene === null;
  box.hidden = !m && !(hint && !stats.preview && !pathTraced);
  if (!m) box.textContent = "no reference for this view: measure again for its error";
  if (m) {  // HDR-FLIP beside the RMSE where the frame carries it; a metric without a value shows "–"
    const value = (v) => (Number.isFinite(v) ? v.toFixed(3) : "–");
    // FLIP is taken at 1, 2, 4, ... samples (it costs about half a second): the samples it is of, if older.
    const flipAt = m.flip_samples && m.flip_samples !== stats.samples ? ` (${m.flip_samples} spl)` : "";
    const flip = m.flip === undefined ? "" : ` · FLIP ${value(m.flip)}${flipAt}`;
    box.textContent = `vs Mitsuba ${stats.reference_spp} spp: rel RMSE ${value(m.rel_rmse)} · 4x box ` +
      `${value(m.rel_rmse4)}${flip} · mean ratio ${value(m.mean_ratio)}`;
  }
}
