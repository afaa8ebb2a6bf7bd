// The "Scene and view" panel: the scene (by its title; its credits in the tooltip), the method, the
// view (only the method's own views; and the GI checkbox, which picks the final or the direct view), the
// frame's resolution, what a drag moves, and the exposure.
import { $, fillSelect } from "../dom.js";
import { bind, send } from "../send.js";
import { methodOf, setting, state } from "../store.js";

let fitMaxSide = 512;  // the largest side "Fit" asks for (the server's, from the hello)
let sentSide = null;  // the side Fit last asked for

export function setup() {
  bind("scene", () => ({ scene: $("scene").value }));
  bind("method", () => {
    // A view the new method does not have would be refused: its final view instead.
    const views = viewsOf($("method").value);
    return views.includes($("viewmode").value) ? { method: $("method").value } : { method: $("method").value, view: "final" };
  }, () => { showMethod(); showViews($("method").value); });
  bind("viewmode", () => ({ view: $("viewmode").value }), () => { $("gi").checked = $("viewmode").value !== "direct"; });
  bind("resolution", () => {
    const [width, height] = frameSize();
    sentSide = width;
    return { width, height };
  });
  bind("exposure", () => ({ exposure: Number($("exposure").value) }), showOutputs);
  bind("tone_map", () => ({ tone_map: $("tone_map").value }));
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
  $("exposure_out").textContent = `${Number($("exposure").value) > 0 ? "+" : ""}${$("exposure").value}`;
}

// The selected method's description from the catalogue, under its select.
function showMethod() {
  const method = methodOf($("method").value);
  $("method_description").textContent = method ? method.description : "";
}

function viewsOf(method) {
  return (state.hello && state.hello.method_views[method]) || [];
}

// The view select holds the views of `method` (the hello's method_views), keeping the one shown.
function showViews(method) {
  const current = $("viewmode").value || "final";
  const views = viewsOf(method);
  fillSelect($("viewmode"), views, views.includes(current) ? current : "final");
}

// What a new stream starts with (not the exposure: the scene's own applies).
export function controls() {
  const [width, height] = frameSize();
  if ($("resolution").value === "fit") sentSide = width;
  return { width, height, method: $("method").value };
}

// The panel from the settings in force (`source`: a shared URL, a refusal, a cancel, a settled frame).
// Fit is the user's choice: only a shared view's own size replaces it (a refused first message, or a
// frame still of the size before a resize, is not one: Fit stays, and sends its side as it does).
export function restore(settings, source = "settled") {
  const fits = $("resolution").value === "fit" && (source !== "shared" || (settings.width === (sentSide ?? frameSide())
    && (!settings.height || settings.height === settings.width)));
  const size = Number.isInteger(settings.width) && settings.width > 0 && (settings.height === undefined
    || (Number.isInteger(settings.height) && settings.height > 0));
  if (size && !fits) {
    // A size Fit did not ask for (a shared view keeps its size: the same frame bit for bit): a fixed
    // choice, named as it is (a shared view may be W x H; the page's own sizes are square).
    const square = !settings.height || settings.height === settings.width;
    const value = square ? String(settings.width) : `${settings.width}x${settings.height}`;
    const label = square ? `${value}²` : `${settings.width}×${settings.height}`;
    if (![...$("resolution").options].some((o) => o.value === value)) $("resolution").add(new Option(label, value));
    $("resolution").value = value;
  }
  for (const [id, key] of [["method", "method"], ["exposure", "exposure"], ["tone_map", "tone_map"], ["scene", "scene"]]) {
    const value = setting(settings, key);
    if (value !== undefined && value !== null) $(id).value = value;
  }
  showMethod();
  showViews($("method").value);
  const view = setting(settings, "view");
  if (view) {
    $("viewmode").value = view;
    $("gi").checked = view !== "direct";
  }
  showOutputs();
}

export const on = {
  // A refused size (a shared URL's width=abc, or one over the server's limit) leaves the frame at the
  // size in force: the page goes back to Fit and asks for its side, as a new page would.
  error(message) {
    if (message.field !== "width" && message.field !== "height") return;
    $("resolution").value = "fit";
    sentSide = undefined;
    sendFitSide();
  },
  hello(hello) {
    const scenes = hello.scenes.map((s) => [s.name, s.title || s.name]);
    fillSelect($("scene"), scenes, hello.settings.scene);
    for (const option of $("scene").options) {
      const scene = hello.scenes.find((s) => s.name === option.value);
      option.title = [scene.name, scene.credits].filter(Boolean).join(" · ");
    }
    fillSelect($("method"), hello.methods.map((m) => m.name), hello.settings.method || hello.methods[0].name);
    for (const option of $("method").options) option.title = methodOf(option.value)?.description || "";
    showMethod();
    showViews($("method").value);
    if (hello.limits?.fit_max_side) fitMaxSide = hello.limits.fit_max_side;
    const toneMap = hello.fields?.tone_map;  // the display's tone maps, named by the request's field
    if (toneMap?.choices) fillSelect($("tone_map"), toneMap.choices, hello.settings.tone_map || toneMap.default);
    sendFitSide();
  },
};

// The frame's side: the chosen one, or with "Fit" the canvas's width in device pixels (a multiple of
// 16, at least 64) capped by the server's fit_max_side, so a phone and a HiDPI screen get sharp frames.
function frameSide() {
  const chosen = $("resolution").value;
  if (chosen !== "fit") return Number(chosen.split("x")[0]);
  const devicePixels = $("view").clientWidth * (window.devicePixelRatio || 1);
  return Math.max(64, Math.min(fitMaxSide, Math.round(devicePixels / 16) * 16));
}

// The frame's [width, height]: the chosen size ("W" for a square, "WxH" as a shared view had it), or Fit's side.
function frameSize() {
  const [width, height] = $("resolution").value.split("x").map(Number);
  return height ? [width, height] : [frameSide(), frameSide()];
}

function sendFitSide() {
  if ($("resolution").value !== "fit" || !state.client) return;
  const side = frameSide();
  if (side === sentSide) return;
  sentSide = side;
  send({ width: side, height: side });
}
