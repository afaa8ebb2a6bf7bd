// Compare mode: a second stream of another method on the same view, drawn over the first behind a
// split the user drags, each half labelled with its method; or an error view against the path-traced
// reference, the false-colour relative error or the HDR-FLIP map, each with its colour bar (a job with
// Cancel; marked stale, with Recompute, once the view changes). The compared stream's refusals are
// shown like the main one's; one before its first frame closes it.
import { currentRequest, fetchErrorView, viewKey } from "./api.js";
import { StreamClient, drawFrame } from "./connection.js";
import { $ } from "./dom.js";
import { endJob, startJob } from "./jobs.js";
import { redraw } from "./marks.js";
import { showError } from "./overlay.js";
import { onFlush, send } from "./send.js";
import { fittedReferenceSpp, setting, settingsInForce, state } from "./store.js";

const LEFT_OUT = ["method", "reference"];  // the compared stream keeps its method and measures nothing
let errorFor = null;  // the view (viewKey) the error view shows
let errorAbort = null;  // stops the error view's request
let errorMode = "error";  // the error view shown: "error" (relative) or "flip"
// The error views: the measure /api/compare draws, the label and the colour bar (ends and gradient;
// the relative one's is the page's style, FLIP's the magma scale of flip-evaluator).
const ERROR_VIEWS = {
  error: { measure: "relative", label: "error vs the reference", low: "darker −25%", high: "+25% brighter than Mitsuba",
    gradient: "", title: "relative error of the luminance against the reference's mean" },
  flip: { measure: "flip", label: "HDR-FLIP vs the reference", low: "FLIP 0 (alike)", high: "1 (most visible)",
    gradient: "linear-gradient(to right, #000004, #3b0f70, #8c2981, #de4968, #fe9f6d, #fcfdbf)",
    title: "HDR-FLIP (NVIDIA): per pixel, how visible the difference from the reference is when flipping between them" },
};

let split = 0.5;  // where the compared layer starts, a fraction of the width
let splitting = false;

export function setup() {
  onFlush(mirror);
  const handle = $("split");
  handle.addEventListener("pointerdown", (event) => {
    handle.setPointerCapture(event.pointerId);
    splitting = true;
  });
  handle.addEventListener("pointermove", (event) => {
    if (!splitting) return;
    const box = $("view").getBoundingClientRect();
    setSplit((event.clientX - box.left) / box.width);
  });
  handle.addEventListener("pointerup", () => { splitting = false; });
  $("stale_recompute").addEventListener("click", () => setCompareMode(errorMode));
  // The halves' labels sit just above the job rows (the colour bar is the last of them), however many.
  const jobs = $("jobs");
  new ResizeObserver(() => jobs.parentElement.style.setProperty("--jobs-height", `${jobs.offsetHeight}px`))
    .observe(jobs);
}

export const on = {
  stats(stats) {
    if (stats.preview) return;
    showLabels();
    const stale = errorFor !== null && viewKey(stats.settings) !== errorFor;
    $("compare").classList.toggle("stale", stale);
    $("stale").hidden = !stale;
    if (stale) $("stale_text").textContent = "The error view is of an earlier view.";
    redraw();  // the marks module saw these stats before #stale changed
  },
};

// "" shows nothing, "error" / "flip" an error view, a method's name that method beside the main stream's.
export function setCompareMode(mode) {
  $("errorbar").hidden = true;
  $("compare").dataset.errorView = "";
  $("compare").classList.remove("stale");
  $("stale").hidden = true;
  redraw();
  errorFor = null;
  errorAbort?.abort();
  endJob("errorview");
  closeCompare();
  if (!mode) showLayer(false);
  else if (Object.hasOwn(ERROR_VIEWS, mode)) showErrorView(mode);
  else openCompare(mode);
}

// The controls the main stream sent, for the compared one (which keeps its own method).
function mirror(controls) {
  const other = state.compare;
  if (!other || !other.client.isOpen) return;
  const mirrored = Object.fromEntries(Object.entries(controls).filter(([key]) => !LEFT_OUT.includes(key)));
  const views = (state.hello && state.hello.method_views[other.method]) || [];
  if ("view" in mirrored && !views.includes(mirrored.view)) delete mirrored.view;  // not a view it has
  if (Object.keys(mirrored).length) other.client.send(mirrored);
}

function openCompare(method) {
  const target = $("compare");
  const other = { method, frames: 0, lastStats: null, client: null };
  Object.defineProperty(other, "socket", { get: () => other.client.socket });
  other.client = new StreamClient({
    reconnect: { firstMs: 250, maxMs: 4000 },  // like the main stream's: a replica gone, it opens again
    onOpen() {  // the same view as the main stream, with the compared method
      const { scene, camera, light, quality, view, ...fields } = settingsInForce();
      const views = (state.hello && state.hello.method_views[method]) || [];
      other.client.send({ ...(scene ? { scene } : {}), ...fields, method, view: views.includes(view) ? view : "final" });
      if (camera || light) other.client.send({ camera, light });
    },
    onMessage(message) {
      if (message.type === "stats") { other.lastStats = message; showLabels(); }
      if (message.type === "error") {
        showError(`Compared ${method}: not applied: ${message.message}`);
        if (!other.frames) { $("compare_mode").value = ""; setCompareMode(""); }
      }
    },
    async onFrame(frame) {
      await drawFrame(target, frame);
      other.frames += 1;
      target.dataset.frames = String(other.frames);
    },
  });
  state.compare = other;
  other.client.open();
  showLayer(true);
}

function closeCompare() {
  if (state.compare) state.compare.client.close();
  state.compare = null;
}

function showLayer(visible) {
  $("compare").hidden = !visible;
  $("split").hidden = !visible;
  setSplit(split);
  showLabels();
}

// Each half says what it shows: the main stream's method on the left, the compared one (or the error
// view) on the right, with the frame size where the path budget made it smaller.
function showLabels() {
  const shown = !$("compare").hidden;
  $("label_main").hidden = $("label_compare").hidden = !shown;
  if (!shown) return;
  const describe = (stats) => {
    if (!stats) return "…";
    const { width, height, settings } = stats;
    return `${setting(settings, "method")}${width !== settings.width ? ` (${width}x${height})` : ""}`;
  };
  $("label_main").textContent = describe(state.lastStats);
  $("label_compare").textContent = state.compare ? describe(state.compare.lastStats) : ERROR_VIEWS[errorMode].label;
}

function setSplit(fraction) {
  split = Math.min(Math.max(fraction, 0), 1);
  const percent = `${(100 * split).toFixed(1)}%`;
  $("compare").style.clipPath = `inset(0 0 0 ${percent})`;
  $("split").style.left = percent;
  $("split").parentElement.style.setProperty("--split", percent);
}

// The views a path-traced reference has (final, direct, indirect): the error view compares one of them.
function referenceViews() {
  const reference = ((state.hello && state.hello.methods) || []).find((m) => m.kind === "path_traced");
  return reference ? reference.views : [];
}

// The colour bar of an error view: its two ends and its gradient.
function showErrorBar(view) {
  const bar = $("errorbar");
  const [low, high] = bar.querySelectorAll("span");
  low.textContent = view.low;
  high.textContent = view.high;
  bar.querySelector("i").style.background = view.gradient;
  bar.title = view.title;
  bar.hidden = false;
}

// The error (`mode`: "error", relative, or "flip") of the current view against its reference, from
// POST /api/compare.
async function showErrorView(mode) {
  errorMode = mode;
  const view = ERROR_VIEWS[mode];
  const body = currentRequest();
  const key = viewKey(settingsInForce());
  const image = referenceViews().includes(body.view) ? body.view : "final";
  body.view = "final";
  body.samples = settingsInForce().max_samples || 1;
  body.reference_spp = fittedReferenceSpp(body.width, body.height);
  const abort = new AbortController();
  errorAbort = abort;
  startJob("errorview", { label: `${mode === "flip" ? "FLIP " : ""}error view against the reference ` +
    `(${body.reference_spp} spp)`, cancel: () => {
    abort.abort();
    $("compare_mode").value = "";
    setCompareMode("");
  } });
  showLayer(false);  // nothing old under the colour bar meanwhile
  let bitmap;
  try {
    bitmap = await fetchErrorView(body, image, view.measure, abort.signal);
  } catch (error) {
    endJob("errorview", abort.signal.aborted ? null : error.message);
    if (!abort.signal.aborted) {  // refused or failed: the select says what is shown, which is no error view
      $("compare_mode").value = "";
      setCompareMode("");
    }
    return;
  }
  endJob("errorview");
  if (abort.signal.aborted) return;  // the user moved on meanwhile
  errorFor = key;
  // The error view's reference is in the server's cache now: the stream measures the view against it
  // (a cache hit, no new path tracing), so the overlay's numbers come with the picture instead of the
  // last frame's "no reference for this view".
  if (!state.lastStats?.metrics) send({ reference: true });
  showErrorBar(view);
  const target = $("compare");
  target.width = bitmap.width;
  target.height = bitmap.height;
  target.getContext("2d").drawImage(bitmap, 0, 0);
  target.dataset.errorView = "1";
  showLayer(true);
}
