// Compare mode: a second stream of another method on the same view, drawn over the first behind a
// split the user drags, or the false-colour error view against the path-traced reference.
import { currentRequest, fetchErrorView } from "./api.js";
import { StreamClient, drawFrame } from "./connection.js";
import { $ } from "./dom.js";
import { showError } from "./overlay.js";
import { onFlush } from "./send.js";
import { settingsInForce, state } from "./store.js";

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
}

// "" shows nothing, "error" the error view, a method's name that method beside the main stream's.
export function setCompareMode(mode) {
  $("errorbar").hidden = true;
  $("compare").dataset.errorView = "";
  closeCompare();
  if (!mode) showLayer(false);
  else if (mode === "error") showErrorView();
  else openCompare(mode);
}

// The controls the main stream sent, for the compared one (which keeps its own method).
function mirror(controls) {
  const other = state.compare;
  if (!other || !other.client.isOpen) return;
  const { method, ...mirrored } = controls;
  if (Object.keys(mirrored).length) other.client.send(mirrored);
}

function openCompare(method) {
  const target = $("compare");
  const other = { method, frames: 0, lastStats: null, client: null };
  Object.defineProperty(other, "socket", { get: () => other.client.socket });
  other.client = new StreamClient({
    onOpen() {  // the same view as the main stream, with the compared method
      const { scene, camera, light, quality, ...fields } = settingsInForce();
      other.client.send({ ...(scene ? { scene } : {}), ...fields, method });
      if (camera || light) other.client.send({ camera, light });
    },
    onMessage(message) {
      if (message.type === "stats") other.lastStats = message;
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
}

function setSplit(fraction) {
  split = Math.min(Math.max(fraction, 0), 1);
  const percent = `${(100 * split).toFixed(1)}%`;
  $("compare").style.clipPath = `inset(0 0 0 ${percent})`;
  $("split").style.left = percent;
}

// The views a path-traced reference has (final, direct, indirect): the error view compares one of them.
function referenceViews() {
  const reference = ((state.hello && state.hello.methods) || []).find((m) => m.kind === "path_traced");
  return reference ? reference.views : [];
}

// The false-colour error of the current view against its reference, from POST /api/compare.
async function showErrorView() {
  const body = currentRequest();
  const image = referenceViews().includes(body.view) ? body.view : "final";
  body.view = "final";
  body.samples = settingsInForce().max_samples || 1;
  $("errorbar").hidden = false;
  let bitmap;
  try {
    bitmap = await fetchErrorView(body, image);
  } catch (error) {
    showError(`error view: ${error.message}`);
    return;
  }
  const target = $("compare");
  target.width = bitmap.width;
  target.height = bitmap.height;
  target.getContext("2d").drawImage(bitmap, 0, 0);
  target.dataset.errorView = "1";
  showLayer(true);
}
