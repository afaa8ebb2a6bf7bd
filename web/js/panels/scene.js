// The "Scene and view" panel: the scene, the method, the view (and the GI checkbox, which picks the
// final or the direct view), the frame's resolution, what a drag moves, and the exposure.
import { $, fillSelect } from "../dom.js";
import { bind, send } from "../send.js";
import { methodOf, state } from "../store.js";

let fitMaxSide = 512;  // the largest side "Fit" asks for (the server's, from the hello)
let sentSide = null;  // the side last asked for
let syncedScene = null;  // the scene whose exposure the slider shows

export function setup() {
  bind("scene", () => ({ scene: $("scene").value }));
  bind("method", () => ({ method: $("method").value }), showMethod);
  bind("viewmode", () => ({ view: $("viewmode").value }));
  bind("resolution", () => { sentSide = frameSide(); return { width: sentSide, height: sentSide }; });
  bind("exposure", () => ({ exposure: Number($("exposure").value) }), showOutputs);
  $("gi").addEventListener("change", () => {
    const view = $("gi").checked ? "final" : "direct";
    $("viewmode").value = view;
    send({ view });
  });
  $("reset_view").addEventListener("click", () => send({ reset_view: true, interactive: false }));
  let resizeTimer = null;  // a window drag resizes many times: send the size it settles on
  new ResizeObserver(() => { clearTimeout(resizeTimer); resizeTimer = setTimeout(sendFitSide, 200); })
    .observe($("view"));
  showOutputs();
}

function showOutputs() {
  $("exposure_out").textContent = $("exposure").value;
}

// The selected method's description from the catalogue, under its select.
function showMethod() {
  const method = methodOf($("method").value);
  $("method_description").textContent = method ? method.description : "";
}

// What a new stream starts with (not the exposure: the scene's own applies).
export function controls() {
  sentSide = frameSide();
  return { width: sentSide, height: sentSide, method: $("method").value };
}

// The panel from settings (a shared URL, a cancel's return to the last frame).
export function restore(settings) {
  const fits = $("resolution").value === "fit" && settings.width === frameSide();
  if (settings.width && !fits) {
    // A shared view keeps its size (the same frame bit for bit): a fixed choice, added if missing.
    const value = String(settings.width);
    const options = [...$("resolution").options];
    if (!options.some((o) => o.value === value)) $("resolution").add(new Option(`${value}²`, value));
    $("resolution").value = value;
  }
  for (const [id, key] of [["method", "method"], ["exposure", "exposure"], ["scene", "scene"]]) {
    if (settings[key] !== undefined && settings[key] !== null) $(id).value = settings[key];
  }
  showMethod();
  if (settings.view) {
    $("viewmode").value = settings.view;
    $("gi").checked = settings.view !== "direct";
  }
  showOutputs();
}

export const on = {
  hello(hello) {
    fillSelect($("scene"), hello.scenes.map((s) => s.name), hello.settings.scene);
    fillSelect($("method"), hello.methods.map((m) => m.name), hello.settings.method);
    showMethod();
    fillSelect($("viewmode"), hello.views, "final");
    if (hello.limits?.fit_max_side) fitMaxSide = hello.limits.fit_max_side;
    sendFitSide();
  },
  stats(stats) {
    if (stats.settings.scene !== syncedScene) {  // a new scene starts with its own exposure (server-set)
      syncedScene = stats.settings.scene;
      $("exposure").value = stats.settings.exposure;
      showOutputs();
    }
  },
};

// The frame's side: the chosen one, or with "Fit" the canvas's width in device pixels (a multiple of
// 16, at least 64) capped by the server's fit_max_side, so a phone and a HiDPI screen get sharp frames.
function frameSide() {
  const chosen = $("resolution").value;
  if (chosen !== "fit") return Number(chosen);
  const devicePixels = $("view").clientWidth * (window.devicePixelRatio || 1);
  return Math.max(64, Math.min(fitMaxSide, Math.round(devicePixels / 16) * 16));
}

function sendFitSide() {
  if ($("resolution").value !== "fit" || !state.client) return;
  const side = frameSide();
  if (side === sentSide) return;
  sentSide = side;
  send({ width: side, height: side });
}
