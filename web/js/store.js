// The page's shared state: one object the modules read and write, and the handle the browser tests
// (and the curious) read as window.ism. What only one module needs stays in that module.

export const STATS_KEPT = 100;  // recent stats messages, newest last (the tests read them)

export const state = {
  client: null,  // the main stream's StreamClient (main.js)
  // What tests and scripts send on: the main stream's client, so that what they send is counted too.
  get socket() { return this.client ? { send: (text) => this.client.send(text) } : null; },
  pending: {},  // controls not sent yet (send.js), merged until the next animation frame
  scheduled: false,
  loading: null,  // the title of the scene asked for, until a frame of it arrives (the busy notice says so)
  frameAt: null,  // performance.now() of the last frame drawn
  frames: 0,  // frames drawn on the main canvas
  lastStats: null,  // the newest stats message of the main stream
  recentStats: [],  // the last STATS_KEPT of them
  hello: null,  // the main stream's hello: scenes, views, methods, legends, light_types, fields, limits, ...
  compare: null,  // the compared stream (compare.js): { client, socket, method, frames, lastStats }
  picked: undefined,  // the object the last click picked (panels/objects.js)
  lastScreenshot: undefined,  // what the last screenshot saved (api.js)
  lastError: null,  // the last refusal or failure shown: { field, message }
  measuredScene: null,  // the scene a reference was last measured in (panels/gi.js): its views without one say so
  measuringScene: null,  // the scene of the measurement running (none: null)
};

// The settings in force: those of the last frame shown.
export function settingsInForce() {
  return state.lastStats ? state.lastStats.settings : {};
}

// A setting of `settings`, or the request field's default where the client never set it (the stream
// reports only what was set: no view means the final view).
export function setting(settings, name) {
  const value = settings ? settings[name] : undefined;
  if (value !== undefined && value !== null) return value;
  return state.hello && state.hello.fields && state.hello.fields[name] ? state.hello.fields[name].default : value;
}

// The request fields that say how a frame is shown, not what is rendered (the field table's `display`):
// changing one shows the same image again, so it is no other view.
export function displayFields() {
  const fields = (state.hello && state.hello.fields) || {};
  return Object.keys(fields).filter((name) => fields[name].display);
}

// The method's descriptor from the hello ({ name, description, kind, views }).
export function methodOf(name) {
  return ((state.hello && state.hello.methods) || []).find((method) => method.name === name);
}

// A buffer view shows data, not radiance: the views a path-traced method has are the radiance ones.
export function isBufferView(view) {
  const traced = ((state.hello && state.hello.methods) || []).find((method) => method.kind === "path_traced");
  return Boolean(traced) && !traced.views.includes(view);
}

// A scene's name for people, from the hello.
export function sceneTitle(name) {
  const scene = ((state.hello && state.hello.scenes) || []).find((s) => s.name === name);
  return scene ? scene.title : name;
}

window.ism = state;
// What each view's colours mean, as the hello gave them (the tests read the names).
Object.defineProperty(window, "LEGENDS", { get: () => (state.hello && state.hello.legends) || {} });

// The reference's samples per pixel for measuring a width x height view: the field's default, or fewer
// where the server's path budget asks, down to its min_fitted_spp (below that the server refuses, naming
// the budget). The stream's own measurement does the same (server/stream/reference.py: fit_reference_spp).
export function fittedReferenceSpp(width, height) {
  const limits = (state.hello && state.hello.limits) || {};
  const asked = setting({}, "reference_spp");
  const fitted = Math.floor((limits.max_reference_paths || Infinity) / (width * height));
  return fitted >= (limits.min_fitted_spp || 1) && fitted < asked ? fitted : asked;
}
