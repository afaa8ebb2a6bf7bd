// Controls go to the server batched: whatever the page sets is merged into state.pending and sent
// at most once per animation frame (the server merges what arrives while a frame renders: latest wins).
import { $ } from "./dom.js";
import { sceneTitle, state } from "./store.js";

const flushListeners = [];

export function send(controls) {
  mergeInto(state.pending, controls);
  if (!state.scheduled) {
    state.scheduled = true;
    requestAnimationFrame(flush);
  }
}

// A control that is an object of fields (a light's cutoff, then its intensity) adds its fields to what is
// pending, so two sliders moved within one animation frame both go; a retype (a new `type`) replaces
// the fields of the old type. Anything else, arrays included, is replaced: latest wins.
function mergeInto(pending, controls) {
  const isFields = (value) => value !== null && typeof value === "object" && !Array.isArray(value);
  for (const [key, value] of Object.entries(controls)) {
    const before = pending[key];
    const retyped = isFields(value) && "type" in value && isFields(before) && before.type !== value.type;
    pending[key] = isFields(value) && isFields(before) && !retyped ? { ...before, ...value } : value;
  }
}

// Add a 2D delta (orbit, pan, light and object moves) to what is pending: drags between two sends add up.
export function accumulate(key, delta) {
  const current = state.pending[key] || [0, 0];
  state.pending[key] = [current[0] + delta[0], current[1] + delta[1]];
  send({ interactive: true });
}

// Zooms multiply: a zoom factor below 1 moves the camera closer.
export function zoomBy(factor) {
  state.pending.zoom = (state.pending.zoom || 1) * factor;
  send({ interactive: true });
}

// Call listener(controls) with every batch sent (the compared stream mirrors them).
export function onFlush(listener) {
  flushListeners.push(listener);
}

function flush() {
  state.scheduled = false;
  if (!state.client || !state.client.ready) return;  // kept in state.pending; start() sends it
  const controls = state.pending;
  if (Object.keys(controls).length === 0) return;
  state.client.send(controls);
  if (controls.scene) state.loading = sceneTitle(controls.scene);  // the busy notice names it
  state.pending = {};
  for (const listener of flushListeners) listener(controls);
}

// Nothing the page asked for is unanswered: the settings in force are what its controls should show.
export function settled() {
  return Object.keys(state.pending).length === 0 && state.client !== null && !state.client.waiting;
}

// Send controls() whenever the input (or select) `id` changes; show() first updates what it displays.
export function bind(id, controls, show = () => {}) {
  const element = $(id);
  element.addEventListener(element.tagName === "SELECT" ? "change" : "input", () => {
    show();
    send(controls());
  });
}
