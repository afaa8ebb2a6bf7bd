// The demo page's wiring: draws the frames of /api/stream on the canvas and routes the stream's
// messages to the modules. Each <details data-panel="name"> section of index.html is run by
// panels/name.js, which may export setup(), controls() (what a new stream starts with),
// restore(settings) (a shared URL, a cancel) and `on`: handlers by message type (hello, stats, ...).
import * as api from "./api.js";
import * as compare from "./compare.js";
import { StreamClient, drawFrame } from "./connection.js";
import { $ } from "./dom.js";
import * as input from "./input.js";
import * as overlay from "./overlay.js";
import { send } from "./send.js";
import * as share from "./share.js";
import { STATS_KEPT, state } from "./store.js";

const RECONNECT_MS = 1500;

const sections = [...document.querySelectorAll("details[data-panel]")];
const panels = await Promise.all(sections.map((section) => import(`./panels/${section.dataset.panel}.js`)));
const modules = [overlay, share, api, compare, input, ...panels];

// On a phone the panel sits below the frame: its sections start folded but the first, so the frame and
// the actions stay in reach (each opens with a tap on its title).
if (window.matchMedia("(max-width: 760px)").matches) {
  for (const section of sections) section.open = section === sections[0];
}

for (const module of modules) module.setup?.();

function dispatch(message) {
  for (const module of modules) module.on?.[message.type]?.(message);
}

function restore(settings) {
  for (const panel of panels) panel.restore?.(settings);
}

// A new stream (or the same after a reconnect) starts from the URL's view if it holds one, else from
// the panels' settings.
function start() {
  const shared = share.sharedSettings();
  if (shared) {
    send(shared);
    restore(shared);
  } else {
    send(Object.assign({}, ...panels.map((panel) => panel.controls?.() || {})));
  }
}

const canvas = $("view");
state.client = new StreamClient({
  reconnectMs: RECONNECT_MS,
  onOpen() { $("fps").textContent = "connected"; },
  onClose() { $("fps").textContent = "disconnected: retrying…"; },
  onMessage(message) {
    if (message.type === "hello") state.hello = message;
    if (message.type === "stats") {
      state.lastStats = message;
      state.recentStats.push(message);
      if (state.recentStats.length > STATS_KEPT) state.recentStats.shift();
    }
    dispatch(message);
    if (message.type === "hello") start();  // the selects are filled from the hello first
    if (message.type === "cancelled") restore(message.settings);
  },
  async onFrame(frame) {
    await drawFrame(canvas, frame);
    state.frameAt = performance.now();
    state.frames += 1;
    canvas.dataset.frameId = String(frame.frameId);
    canvas.dataset.frames = String(state.frames);
  },
}).open();
