// A scene's light presets (the hello's and stats' scene_light_presets: name -> a lights entry, "default"
// the scene's own light) and the request fields some go with (scene_light_preset_settings: the Sibenik
// sun's vpl_sampling), for the Lights panel.
import { setting, state } from "./store.js";

export const presets = { lights: {}, settings: {} };
const before = {};  // the values those fields had before a preset set them

export function setPresets(lights, settings) {
  if (lights) presets.lights = lights;
  if (settings) presets.settings = settings;
}

// The fields a preset goes with: its own, and for those the scene's other presets set, the values in
// force before one of them set it (else the defaults): the spot after the sun goes back to what it had.
export function presetSettings(name) {
  const own = presets.settings[name] || {};
  const out = {};
  for (const key of new Set(Object.values(presets.settings).flatMap((fields) => Object.keys(fields)))) {
    if (key in own && !(key in before)) before[key] = setting(state.lastStats && state.lastStats.settings, key);
    out[key] = key in own ? own[key] : (key in before ? before[key] : setting(null, key));
    if (!(key in own)) delete before[key];
  }
  return out;
}

// Whether a light has every field of a preset (numbers to 6 digits: the settings went through JSON).
export function sameLight(preset, light) {
  const same = (a, b) => (Array.isArray(a) ? Array.isArray(b) && a.length === b.length && a.every((x, i) => same(x, b[i]))
    : typeof a === "number" ? typeof b === "number" && Math.abs(a - b) <= 1e-6 * Math.max(1, Math.abs(a)) : a === b);
  return Object.entries(preset).every(([key, value]) => same(value, light[key]));
}
