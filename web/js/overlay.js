// The overlay over the frame: the stats line, the frame-time graph, the per-pass bar and its legend,
// the accumulation progress, the error against the reference, the view's legend, the "rendering…"
// notice with its Cancel, and the error box.
import { $ } from "./dom.js";
import { send } from "./send.js";
import { methodOf, state } from "./store.js";

// A colour per pass (a display choice of the page; a pass not listed is grey).
const PASS_COLOURS = {
  gbuffer: "#4e79a7", shadow: "#59a14f", direct: "#edc948", rsm: "#b07aa1", vpl: "#ff9da7",
  ism_splat: "#f28e2b", pullpush: "#e15759", indirect: "#76b7b2", blur: "#9c755f", compose: "#bab0ac",
  vpl_overlay: "#d37295", present: "#8cd17d", readback: "#666",
};
const SLOW_FRAME_MS = 300;  // a frame slower than this shows "rendering… 1.2 s" and a Cancel

export function setup() {
  $("overlay_toggle").addEventListener("click", toggleOverlay);
  $("help_toggle").addEventListener("click", () => { $("help").hidden = !$("help").hidden; });
  $("cancel").addEventListener("click", () => send({ cancel: true }));  // the server answers "cancelled"
  setInterval(showBusy, 100);
}

export const on = {
  hello(hello) {
    $("device").textContent = `Renderer: ${hello.device.renderer || "?"}`;
  },
  stats: showStats,
  error(message) { showError(message.message); },
  cancelled() {
    state.sentAt = null;
    $("busy").hidden = true;
  },
};

export function showError(message) {
  const box = $("error");
  box.textContent = message;
  box.hidden = false;
  clearTimeout(showError.timer);
  showError.timer = setTimeout(() => { box.hidden = true; }, 4000);
}

function toggleOverlay() {
  const overlay = $("overlay");
  overlay.hidden = !overlay.hidden;
  $("overlay_toggle").textContent = overlay.hidden ? "Show overlay" : "Hide overlay";
}

// "rendering… 1.2 s" while the controls sent last have no frame yet, once that takes a while.
function showBusy() {
  const waiting = state.sentAt != null && (state.frameAt == null || state.frameAt < state.sentAt);
  const elapsed = waiting ? performance.now() - state.sentAt : 0;
  $("busy").hidden = elapsed < SLOW_FRAME_MS;
  if (elapsed >= SLOW_FRAME_MS) $("busy_text").textContent = `rendering… ${(elapsed / 1000).toFixed(1)} s`;
}

function showStats(stats) {
  const latency = stats.latency_ms == null ? "" : ` · input→frame ${stats.latency_ms.toFixed(0)} ms`;
  const kb = stats.bytes ? ` · ${(stats.bytes / 1024).toFixed(0)} KB` : "";
  $("fps").textContent = `${stats.fps.toFixed(1)} fps · ${stats.render_ms.toFixed(0)} ms · ` +
    `${stats.width}x${stats.height} · ${stats.vpl_count} VPLs${stats.preview ? " · preview" : ""}${latency}${kb}`;
  drawFrameTimes();
  showPasses(stats.passes);
  $("credits").textContent = stats.credits ? `Scene: ${stats.credits}` : "";
  showProgress(stats);
  showMetrics(stats);
  const legends = (state.hello && state.hello.legends) || {};
  $("legend").textContent = legends[stats.settings.view] || stats.settings.view;
}

// The per-pass bar (widths in proportion to the time) and its legend.
function showPasses(passes) {
  const total = Object.values(passes).reduce((a, b) => a + (b || 0), 0);
  const bar = $("passbar");
  const legend = $("passlegend");
  bar.replaceChildren();
  legend.replaceChildren();
  for (const [name, ms] of Object.entries(passes)) {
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

// "16 / 64 samples" while a still view accumulates (a path-traced method counts samples per pixel).
function showProgress(stats) {
  const pathTraced = methodOf(stats.settings.method)?.kind === "path_traced";
  const target = pathTraced ? stats.settings.reference_spp : stats.max_samples;
  const box = $("progress");
  box.hidden = stats.preview || !target || target <= 1;
  $("progress_text").textContent = `${stats.samples} / ${target} ${pathTraced ? "spp" : "samples"}`;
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
