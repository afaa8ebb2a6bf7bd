// The page's shared state: one object the modules read and write, and the handle the browser tests
// (and the curious) read as window.ism. What only one module needs stays in that module.

export const STATS_KEPT = 100;  // recent stats messages, newest last (the tests read them)

export const state = {
  client: null,  // the main stream's StreamClient (main.js)
  get socket() { return this.client ? this.client.socket : null; },  // its WebSocket: tests send on it
  pending: {},  // controls not sent yet (send.js), merged until the next animation frame
  scheduled: false,
  sentAt: null,  // performance.now() of the last controls sent, for the "rendering…" notice
  frameAt: null,  // ... and of the last frame drawn
  frames: 0,  // frames drawn on the main canvas
  lastStats: null,  // the newest stats message of the main stream
  recentStats: [],  // the last STATS_KEPT of them
  hello: null,  // the main stream's hello: scenes, views, methods, legends, light_types, limits, ...
  compare: null,  // the compared stream (compare.js): { client, socket, method, frames, lastStats }
  picked: undefined,  // the object the last click picked (panels/objects.js)
  lastScreenshot: undefined,  // what the last screenshot saved (api.js)
};

// The settings in force: those of the last frame shown.
export function settingsInForce() {
  return state.lastStats ? state.lastStats.settings : {};
}

// The method's descriptor from the hello ({ name, description, kind, views }).
export function methodOf(name) {
  return ((state.hello && state.hello.methods) || []).find((method) => method.name === name);
}

window.ism = state;
// What each view's colours mean, as the hello gave them (the tests read the names).
Object.defineProperty(window, "LEGENDS", { get: () => (state.hello && state.hello.legends) || {} });
