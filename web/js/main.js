// The demo page's wiring: draws the frames of /api/stream on the canvas and routes the stream's
// messages to the modules. Each <details data-panel="name"> section of index.html is run by
// panels/name.js, which may export setup(), controls() (what a new stream starts with),
// restore(settings) (the settings in force: a shared URL, a refusal, a cancel, a settled frame) and
// `on`: handlers by message type (hello, stats, ...).
//
// The page state is the server's: whenever nothing the page sent is unanswered, the panels show the
// settings of the last frame; a refused control is put back to the value in force, with the reason.
import * as api from "./api.js";
import * as compare from "./compare.js";
import { StreamClient, drawFrame } from "./connection.js";
import { $, describeFields } from "./dom.js";
import * as help from "./help.js";
import * as input from "./input.js";
import * as jobs from "./jobs.js";
import * as marks from "./marks.js";
import * as overlay from "./overlay.js";
import { onFlush, send, settled } from "./send.js";
import * as share from "./share.js";
import { STATS_KEPT, isBufferView, setting, state } from "./store.js";
import { stretchContrast } from "./stretch.js";
import { isAtlasView } from "./atlas.js";

const RECONNECT = { firstMs: 250, maxMs: 4000 };  // connection.js's backoff
const CLOSES = { 1001: "the server went away", 1006: "the connection dropped", 1012: "the server is restarting",
  1013: "the server is busy or draining" };

const sections = [...document.querySelectorAll("details[data-panel]")];
const panels = await Promise.all(sections.map((section) => import(`./panels/${section.dataset.panel}.js`)));
const modules = [overlay, jobs, marks, share, api, compare, input, help, ...panels];

// On a phone the panel sits below the frame: its sections start folded but the first, so the frame and
// the actions stay in reach (each opens with a tap on its title).
if (window.matchMedia("(max-width: 760px)").matches) {
  for (const section of sections) section.open = section === sections[0];
}

for (const module of modules) module.setup?.();

function dispatch(message) {
  for (const module of modules) module.on?.[message.type]?.(message);
}

// `source`: where the settings come from, "shared" (a URL's view), "refused", "cancelled" or "settled"; a
// panel may take them differently (the scene panel keeps Fit unless a shared view names a size).
function restore(settings, source) {
  for (const panel of panels) panel.restore?.(settings, source);
}

// A stream closed by the server or the network: say so until the next stream's hello (the attempts are
// counted on the notice).
function showReconnecting(event) {
  const notice = $("reconnecting");
  notice.hidden = false;
  notice.dataset.closes = String(Number(notice.dataset.closes || 0) + 1);
  notice.dataset.code = String(event.code);
  notice.title = CLOSES[event.code] || `the stream closed (${event.code})`;
  // The why in words, not only in the title: a class sees the frame restart its samples after it.
  notice.textContent = `${notice.title}: reconnecting… (the view comes back, its samples start again)`;
  $("fps").textContent = "disconnected: reconnecting…";
  dispatch({ type: "closed", code: event.code });  // what ran on that stream stops showing as running
}

// A new stream (or the same after a reconnect, maybe on another replica) starts from the URL's view if
// it holds one, else from the panels' settings: its first frame waits for these (the stream was opened
// with hold=1), so a reconnect shows the view the page had, with what the user changed while the stream
// was away (kept in state.pending, send.js) on top.
let streams = 0;
function start() {
  streams += 1;
  // A Stop, Cancel or Resume pressed while away was of the old stream's frame: not of this one's.
  const { cancel, resume, ...away } = streams > 1 ? state.pending : {};
  if (streams > 1) state.pending = {};
  const shared = share.sharedSettings();
  if (!shared && location.hash.length > 1) {  // say so, rather than show the default view without a word
    overlay.showError("Not applied: this link's view (the part after #) could not be read. The controls show "
      + "the settings in force.");
    state.lastError = { field: null, message: "the link's view could not be read" };
  }
  // A scene chosen while away: the link's view without what is the old scene's own, as a switch keeps it.
  if (shared && away.scene !== undefined && away.scene !== shared.scene) {
    for (const key of share.OF_THE_SCENE) delete shared[key];
  }
  if (shared) {
    const own = Object.assign({}, ...panels.map((panel) => panel.controls?.() || {}));
    const names = share.sharedNames();
    if (!names.has("width") && !names.has("height")) Object.assign(shared, { width: own.width, height: own.height });
    // The panels show the view with the plain settings changed while away (light fields and drags show
    // with the first frame's settings).
    const changed = Object.entries(away).filter(([key, value]) => key in shared && (value === null || typeof value !== "object"));
    restore({ ...shared, ...Object.fromEntries(changed) }, "shared");
    const { light, ...controls } = shared;
    send(controls);
  } else {
    send(Object.assign({}, ...panels.map((panel) => panel.controls?.() || {})));
  }
  send(away);
}

// A stream's first message (the view it starts from), until the server answers it. The server applies
// a message all or nothing, so one bad value in a shared URL would lose the whole view: when that
// message is refused, its parts are sent again one by one (the scene first, which resets the rest),
// and only the bad part is refused again.
let startControls = null;
onFlush((controls) => { if (state.client.sent === 1) startControls = controls; });

function resendApart(controls) {
  const { scene, width, height, ...rest } = controls;
  // The size is one part: a refused width must not leave the height applied (a stretched frame).
  const size = Object.fromEntries(Object.entries({ width, height }).filter(([, value]) => value !== undefined));
  const parts = [...(scene === undefined ? [] : [{ scene }]), ...(Object.keys(size).length ? [size] : []),
    ...Object.entries(rest).map(([key, value]) => ({ [key]: value }))];
  if (parts.length > 1) for (const part of parts) state.client.send(part);
}

// A refusal in words: what was not applied and why; the controls go back to what is in force. The
// refusals of a first message's parts, resent apart, are shown together (a URL with two bad values
// names both).
let apart = null;  // while those parts are answered: { until: the last part's message number, refused: [...] }
function refuse(message) {
  state.lastError = { field: message.field, message: message.message };
  if (apart && message.messages > apart.until) apart = null;
  if (apart) apart.refused.push(message.message);
  const shown = apart ? apart.refused : [message.message];
  overlay.showError(`Not applied: ${shown.join("; ")}. The controls show the settings in force.`);
  if (message.settings) restore(message.settings, "refused");
  if (startControls && message.messages === 1) {
    resendApart(startControls);
    apart = { until: state.client.sent, refused: [] };
  }
  startControls = null;
}

const canvas = $("view");
let drawn = Promise.resolve();  // the frames drawn so far
const arrived = new Map();  // frame id -> frame waiting for its stats
state.client = new StreamClient({
  reconnect: RECONNECT,
  onOpen() { $("fps").textContent = "connected"; arrived.clear(); },
  onClose: showReconnecting,
  onMessage(message) {
    if (message.type === "hello") {
      state.hello = message;
      $("reconnecting").hidden = true;
      describeFields(message.fields);
    }
    if (message.type === "stats") {
      if (message.messages >= 1) startControls = null;  // answered
      if (apart && message.messages >= apart.until) apart = null;
      state.lastStats = message;
      state.recentStats.push(message);
      if (state.recentStats.length > STATS_KEPT) state.recentStats.shift();
    }
    dispatch(message);
    if (message.type === "hello") start();  // the selects are filled from the hello first
    if (message.type === "error") refuse(message);
    if (message.type === "cancelled") restore(message.settings, "cancelled");
    if (message.type === "stats" && !message.preview && settled()) restore(message.settings, "settled");
    if (message.type === "stats") drawWith(message);
  },
  onFrame(frame) { arrived.set(frame.frameId, frame); },  // drawn when its stats (right behind it) say what it is
}).open();

// A frame is drawn once its stats came (they follow it at once): a still buffer view is then drawn
// contrast-stretched. Frames draw in their order; one that fails to decode is skipped.
function drawWith(stats) {
  const frame = arrived.get(stats.frame_id);
  for (const id of arrived.keys()) if (id <= stats.frame_id) arrived.delete(id);
  if (!frame) return;
  lastDrawn = { frame, stats };
  draw(frame, stats);
}

function draw(frame, stats) {
  const view = setting(stats.settings, "view");
  const stretch = !stats.preview && $("stretch").checked && isBufferView(view);
  drawn = drawn.then(() => drawFrame(canvas, frame)).then(() => {
    if (stretch) stretchContrast(canvas.getContext("2d"), { marker: isAtlasView(view) });
    showFrame(frame);
  }, () => {});
}

// The checkbox governs the frame on screen: a still view sends no new frame, so its last is drawn again.
let lastDrawn = null;
$("stretch").addEventListener("change", () => { if (lastDrawn) draw(lastDrawn.frame, lastDrawn.stats); });

function showFrame(frame) {
  fitFrameBox(frame);
  state.frameAt = performance.now();
  state.frames += 1;
  canvas.dataset.frameId = String(frame.frameId);
  canvas.dataset.frames = String(state.frames);
  canvas.dataset.format = String(frame.format);  // 1 JPEG, 2 PNG (a still buffer view)
}

// The frame's box takes the frame's shape (the page's own sizes are square; a shared view may not be),
// inside the square the stage gives it, so the image is never stretched and the marks stay on it.
function fitFrameBox(frame) {
  const box = canvas.parentElement;
  const shape = `${frame.width}/${frame.height}`;
  if (box.dataset.shape === shape) return;
  box.dataset.shape = shape;
  box.style.aspectRatio = `${frame.width} / ${frame.height}`;
  box.style.width = frame.height > frame.width ? `${(100 * frame.width) / frame.height}%` : "";
  box.style.margin = frame.height > frame.width ? "0 auto" : "";
}
