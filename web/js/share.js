// Shareable views: the URL's fragment holds the settings in force that differ from a new stream's (the
// hello's settings), readable: `#vpl_count=32&camera.position=0.31,0.27,-0.79&objects.short_block.rotate_deg=0,30,0`.
// Opening it sends the hello's settings with those on top as the first controls (the stream holds its
// first frame for them), so the first frame is the shared one. A light of another type than the
// default's, or one more, is written whole (with its type) and replaces the default's; another scene
// writes its camera, lights and exposure whole. Fragments of JSON (older links) are read too.
import { state } from "./store.js";

const WHOLE_WITH_SCENE = ["camera", "lights", "exposure"];  // another scene's defaults are not the hello's
const LEFT_OUT = ["light", "object"];  // the selected light is in `lights`; the selection is not a view
// What a scene switch replaces by the new scene's own (server/stream/controls.py: Controls.for_scene).
export const OF_THE_SCENE = ["camera", "lights", "light", "light_index", "objects", "object", "exposure"];

const same = (a, b) => JSON.stringify(a) === JSON.stringify(b);

// The fragment's [path, value] pairs of `settings` against `defaults`.
export function difference(settings, defaults) {
  const pairs = [];
  const otherScene = settings.scene !== defaults.scene;
  for (const [key, value] of Object.entries(settings)) {
    if (LEFT_OUT.includes(key) || value === null || value === undefined) continue;
    const base = otherScene && WHOLE_WITH_SCENE.includes(key) ? undefined : defaults[key];
    if (key === "lights") {
      value.forEach((light, i) => {
        const was = base && base[i] && base[i].type === light.type ? base[i] : null;
        for (const [field, v] of Object.entries(light)) {
          if (!was || !same(was[field], v)) pairs.push([`lights.${i}.${field}`, v]);
        }
        if (!was && !("type" in light)) pairs.push([`lights.${i}.type`, "spot"]);
      });
      if (base && value.length < base.length) pairs.push(["lights.count", value.length]);
    } else if (value && typeof value === "object" && !Array.isArray(value)) {
      for (const [name, v] of Object.entries(value)) {
        if (v && typeof v === "object" && !Array.isArray(v)) {
          for (const [field, w] of Object.entries(v)) {
            if (!same((base?.[name] || {})[field], w)) pairs.push([`${key}.${name}.${field}`, w]);
          }
        } else if (!same(base?.[name], v)) pairs.push([`${key}.${name}`, v]);
      }
    } else if (!same(base, value)) pairs.push([key, value]);
  }
  // In the request fields' order (the hello's), whatever order the settings were set in: the same view
  // is the same URL, so a page opened from a link does not rewrite it.
  const order = Object.keys((state.hello && state.hello.fields) || {});
  const rank = (path) => { const at = order.indexOf(path.split(".")[0]); return at < 0 ? order.length : at; };
  return pairs.map((pair, i) => [pair, i]).sort(([a, i], [b, j]) => rank(a[0]) - rank(b[0]) || i - j).map(([pair]) => pair);
}

export function encode(pairs) {
  const text = (v) => (Array.isArray(v) ? v.map(String).join(",") : encodeURIComponent(String(v)));
  return pairs.map(([path, value]) => `${path}=${text(value)}`).join("&");
}

function parseValue(text) {
  const one = (t) => {
    if (t === "true" || t === "false") return t === "true";
    if (t === "null") return null;
    return t !== "" && Number.isFinite(Number(t)) ? Number(t) : decodeURIComponent(t);
  };
  return text.includes(",") ? text.split(",").map(one) : one(text);
}

// The settings a fragment stands for, on top of `defaults` (the hello's).
export function decode(fragment, defaults) {
  const settings = JSON.parse(JSON.stringify(defaults));
  const pairs = fragment.split("&").filter(Boolean).map((pair) => {
    const at = pair.indexOf("=");
    return [pair.slice(0, at).split("."), parseValue(pair.slice(at + 1))];
  });
  const scene = pairs.find(([path]) => path[0] === "scene");
  if (scene && scene[1] !== defaults.scene) for (const key of WHOLE_WITH_SCENE) delete settings[key];
  const patches = [];  // per light index: its fields in the fragment
  let count = null;
  for (const [path, value] of pairs) {
    if (path[0] === "lights") {
      if (path[1] === "count") count = value;
      else (patches[Number(path[1])] ||= {})[path[2]] = value;
      continue;
    }
    let target = settings;
    for (const key of path.slice(0, -1)) {
      if (typeof target[key] !== "object" || target[key] === null) target[key] = {};
      target = target[key];
    }
    target[path[path.length - 1]] = value;
  }
  if (patches.length || count !== null) {
    const base = settings.lights || [];
    const length = Math.max(count ?? base.length, patches.length);
    settings.lights = Array.from({ length }, (_, i) => {
      const patch = patches[i];
      if (!patch) return base[i] || { type: "spot" };
      return "type" in patch ? patch : { ...base[i], ...patch };  // another type: written whole
    });
  }
  return settings;
}

// What a new stream shows: the hello's settings, and each request field's default where they do not
// say (a fragment leaves out what equals them).
function defaults() {
  const fields = Object.fromEntries(Object.entries(state.hello.fields || {}).map(([name, spec]) => [name, spec.default]));
  return { ...fields, ...state.hello.settings };
}

// Older links hold a fragment of JSON instead of name=value pairs.
const isJson = (fragment) => fragment.startsWith("%7B") || fragment.startsWith("{");

// The top-level names the URL's fragment sets (a view without a size is shown at the page's own).
export function sharedNames() {
  const fragment = location.hash.slice(1);
  try {
    if (isJson(fragment)) return new Set(Object.keys(JSON.parse(decodeURIComponent(fragment))));
  } catch {
    return new Set();
  }
  return new Set(fragment.split("&").filter(Boolean).map((pair) => pair.split("=")[0].split(".")[0]));
}

// The settings of the URL this page was opened with (on top of the hello's), or null.
export function sharedSettings() {
  const fragment = location.hash.slice(1);
  if (fragment.length < 2 || !state.hello) return null;
  try {
    if (isJson(fragment)) return JSON.parse(decodeURIComponent(fragment));
    const { light, ...base } = state.hello.settings;
    return decode(fragment, base);
  } catch {
    return null;
  }
}

export const on = {
  stats(stats) {  // a preview is on its way to a full frame: the URL names the full one
    if (stats.preview || !state.hello) return;
    const hash = `#${encode(difference(stats.settings, defaults()))}`;
    if (hash !== location.hash && !(hash === "#" && !location.hash)) history.replaceState(null, "", hash);
  },
};
