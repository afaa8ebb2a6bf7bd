// The frame's gestures and the page's keys: drag to orbit (or what "Drag moves" picks), right- or
// Ctrl-drag to pan, Shift-drag to aim the selected light, Alt-drag to move it, a click picks the
// object under it, the wheel zooms; on a touch screen one finger drags, two pan and pinch-zoom. An
// orbit turns by a fixed angle per canvas width, so a swipe across a phone turns as far as one across a
// desktop frame. A drag in "the object pressed on" mode first picks what is under the press: the
// server answers picks in order, so the drag moves that object, never the one selected before.
import { atlasClick } from "./atlas.js";
import { $ } from "./dom.js";
import { accumulate, send, zoomBy } from "./send.js";
import { state } from "./store.js";

const ORBIT_DEG_PER_WIDTH = 150;  // a drag across the whole frame turns the camera this far
const AIM_DEG_PER_WIDTH = 110;
const CLICK_PIXELS = 3;  // a press and release closer than this is a click, not a drag
const ORBIT_KEYS = { ArrowLeft: [-5, 0], ArrowRight: [5, 0], ArrowUp: [0, -5], ArrowDown: [0, 5] };
const ZOOM_KEY_FACTOR = 0.9;

const canvas = $("view");
const touches = new Map();  // pointer id -> position of each finger down
let drag = null;  // { mode, x, y, startX, startY } while a pointer drags
let pinch = null;  // { distance, x, y } of two fingers
const settleTimers = {};

export function setup() {
  canvas.addEventListener("contextmenu", (event) => event.preventDefault());
  canvas.addEventListener("pointerdown", startDrag);
  canvas.addEventListener("pointermove", moveDrag);
  canvas.addEventListener("pointerup", endDrag);
  canvas.addEventListener("pointercancel", endDrag);
  canvas.addEventListener("wheel", zoomWheel, { passive: false });
  document.addEventListener("keydown", pressKey);
}

// After a burst of wheel or key input, one non-interactive frame: the full-quality one.
function settleAfter(name, ms) {
  clearTimeout(settleTimers[name]);
  settleTimers[name] = setTimeout(() => send({ interactive: false }), ms);
}

function pinchState() {
  const [a, b] = [...touches.values()];
  return { distance: Math.hypot(a.x - b.x, a.y - b.y), x: (a.x + b.x) / 2, y: (a.y + b.y) / 2 };
}

function dragMode(event) {
  if (event.altKey) return "light_move";
  if (event.shiftKey) return "light_aim";
  if (event.button === 2 || event.ctrlKey) return "pan";
  return { light: "light_move", object: "object_move" }[$("drag_mode").value] || "orbit";
}

// The event's point as fractions of the frame from its top left.
function framePoint(event) {
  const box = canvas.getBoundingClientRect();
  return [(event.clientX - box.left) / box.width, (event.clientY - box.top) / box.height];
}

function startDrag(event) {
  canvas.focus({ preventScroll: true });  // the keys act on the frame, not on the last select used
  if (event.pointerType === "touch") {
    touches.set(event.pointerId, { x: event.clientX, y: event.clientY });
    if (touches.size === 2) { drag = null; pinch = pinchState(); }
  }
  canvas.setPointerCapture(event.pointerId);
  if (touches.size >= 2) return;
  drag = { mode: dragMode(event), x: event.clientX, y: event.clientY, startX: event.clientX, startY: event.clientY };
  if (drag.mode === "object_move") send({ pick: framePoint(event) });  // the object pressed on
  canvas.style.cursor = "grabbing";
}

function moveDrag(event) {
  if (touches.has(event.pointerId)) touches.set(event.pointerId, { x: event.clientX, y: event.clientY });
  const size = canvas.clientHeight || 512;
  if (touches.size === 2 && pinch) {
    const now = pinchState();
    accumulate("pan", [(now.x - pinch.x) / size, (now.y - pinch.y) / size]);
    if (now.distance > 0 && pinch.distance > 0) zoomBy(pinch.distance / now.distance);
    pinch = now;
    return;
  }
  if (!drag) return;
  const dx = event.clientX - drag.x;
  const dy = event.clientY - drag.y;
  drag.x = event.clientX;
  drag.y = event.clientY;
  // Each mode is the control key it sends: a 2D delta the server turns into the motion.
  const width = canvas.clientWidth || 512;
  if (drag.mode === "orbit") accumulate("orbit", [dx, dy].map((d) => (d * ORBIT_DEG_PER_WIDTH) / width));
  else if (drag.mode === "light_aim") accumulate("light_aim", [dx, -dy].map((d) => (d * AIM_DEG_PER_WIDTH) / width));
  else accumulate(drag.mode, [dx / size, dy / size]);  // pan, light_move, object_move: fractions of the frame
}

function endDrag(event) {
  if (touches.delete(event.pointerId) && touches.size < 2 && pinch) {
    pinch = null;
    send({ interactive: false });
    return;
  }
  if (!drag) return;
  const moved = Math.hypot(event.clientX - drag.startX, event.clientY - drag.startY);
  if (event.type === "pointerup" && moved < CLICK_PIXELS) {  // a click: zoom an atlas' tile, else pick there
    send(atlasClick(state.lastStats, framePoint(event)) || { pick: framePoint(event) });
  }
  drag = null;
  canvas.style.cursor = "grab";
  send({ interactive: false });
}

function zoomWheel(event) {
  event.preventDefault();
  // The wheel's delta, not its sign: a trackpad sends many small deltas, a wheel a few large ones
  // (deltaMode 1 counts lines). 100 pixels of delta zoom by e^0.1.
  const pixels = event.deltaY * (event.deltaMode === 1 ? 16 : event.deltaMode === 2 ? 400 : 1);
  zoomBy(Math.exp(Math.max(-1, Math.min(1, pixels / 1000))));
  settleAfter("wheel", 150);
}

// The keys act as the page's buttons do (O, H, G, R), or move the camera (arrows, + and -).
function pressKey(event) {
  if (event.target.closest("input, select, textarea") || event.ctrlKey || event.metaKey || event.altKey) return;
  const key = event.key.length === 1 ? event.key.toLowerCase() : event.key;
  if (ORBIT_KEYS[key]) { accumulate("orbit", ORBIT_KEYS[key]); settleAfter("keys", 200); }
  else if (key === "+" || key === "=") { zoomBy(ZOOM_KEY_FACTOR); settleAfter("keys", 200); }
  else if (key === "-") { zoomBy(1 / ZOOM_KEY_FACTOR); settleAfter("keys", 200); }
  else if (key === "r") $("reset_view").click();
  else if (key === "o") $("overlay_toggle").click();
  else if (key === "h" || key === "?") $("help_toggle").click();
  else if (key === "g") { $("gi").checked = !$("gi").checked; $("gi").dispatchEvent(new Event("change")); }
  else if (key === "l") $("drag_mode").value = $("drag_mode").value === "light" ? "orbit" : "light";
  else return;
  event.preventDefault();
}
