// The "Lights" panel: select, add (up to 8), remove and retype lights, and a slider for each field of
// the selected light's type that the hello's light_types schema gives a slider (intensity, cone, ...).
// Each slider sends only its own field, so the rest of the light stays as it is. Position, target and
// direction have no slider: drags set them (input.js's light_move and light_aim); the frame shows
// where each light is (marks.js). A slider's number is the value in force, not its rounded position.
import { $, fillSelect, make } from "../dom.js";
import { showError } from "../overlay.js";
import { bind, send, settled } from "../send.js";
import { presetSettings, presets, sameLight, setPresets } from "../presets.js";
import { settingsInForce, state } from "../store.js";

const MAX_LIGHTS = 8;
const SLIDER_STEPS = 160;  // a slider without a step in the schema moves in this many steps
// The element ids of the sliders the page had before they came from the schema (the tests and users'
// scripts select them); a field not named here gets a slider with the field's name as its id.
const PAGE_IDS = { irradiance: "intensity", cutoff_deg: "cutoff", beam_deg: "beam" };

let lights = [];  // every light of the settings in force
let light = null;  // the selected one
let signature = null;  // what the controls were last set from (see syncLights)
let sliders = {};  // field name -> { field, value() } of the sliders shown
const CUSTOM = "custom";  // the preset select's entry while the lights are none of the presets
// The fields each light last had in force as each type, by scene, light and type: retyping a light
// back (point, then directional, then point) brings back where it was and how bright, not the scene's
// defaults for that type.
const asTyped = new Map();
let where = { scene: null, index: 0 };
const typedKey = (scene, index, type) => `${scene}|${index}|${type}`;

export function setup() {
  bind("light_type", () => {
    const type = $("light_type").value;
    const before = asTyped.get(typedKey(where.scene, where.index, type));
    return { light: before ? { ...before, type } : { type }, interactive: false };
  });
  bind("light_select", () => ({ light_index: $("light_select").selectedIndex }));
  $("light_add").addEventListener("click", addLight);
  $("light_remove").addEventListener("click", removeLight);
  $("light_preset").addEventListener("change", () => {
    const name = $("light_preset").value;
    if (presets.lights[name]) send({ lights: [presets.lights[name]], light_index: 0, interactive: false,
      ...presetSettings(name) });
  });
}

export const on = {
  hello(hello) {
    const types = Object.keys(hello.light_types);
    fillSelect($("light_type"), types, types[0]);
    setPresets(hello.scene_light_presets, hello.scene_light_preset_settings);
    syncLights(hello.settings, true);
  },
  stats(stats) {
    setPresets(stats.scene_light_presets, stats.scene_light_preset_settings);
    // Not while lights sent are unanswered: a frame of the controls before them would put back the list
    // the next quick Add or Remove builds on (seven quick Removes left two lights now and then).
    if (settled()) syncLights(stats.settings);
  },
};

// The settings in force: the controls are rebuilt where the lights changed in kind, else their values set.
export function restore(settings) {
  if (!settings.lights && !settings.light) return;
  syncLights(settings);
  for (const [name, slider] of Object.entries(sliders)) slider.set(light[name]);
}

// A new point light that lights the scene without hiding another: halfway from the selected light to
// what it aims at (a point light: towards the camera's target; a sun: above that target), moved aside
// from any light already near there (placedApart), at a quarter of the
// brightest light's intensity (of the selected one's, each new light came out a quarter of the last).
function addLight() {
  const next = lights.map((l) => ({ ...l }));
  if (next.length >= MAX_LIGHTS) { showError(`at most ${MAX_LIGHTS} lights`); return; }
  const camera = settingsInForce().camera || state.hello.settings.camera;
  const lerp = (a, b, t) => a.map((v, i) => v + t * (b[i] - v));
  const reach = Math.hypot(...camera.target.map((v, i) => v - camera.position[i]));
  let position;
  if (light.position) position = lerp(light.position, light.target || camera.target, 0.5);
  else position = camera.target.map((v, i) => v + (i === 1 ? 0.3 * reach : 0));
  position = placedApart(position, camera, reach, next);
  const peakOf = (l) => Math.max(...(l.intensity || (l.irradiance || [1, 1, 1]).map((v) => v * reach * reach)));
  const intensity = Number((0.25 * Math.max(...next.map(peakOf))).toPrecision(3));
  next.push({ type: "point", position: position.map((v) => Number(v.toFixed(4))), intensity: [intensity, intensity, intensity] });
  sendLights(next, next.length - 1);
}

// A place for a new light near `position`, apart from the `others`, inside the scene's box (shrunk by
// a tenth: a light stepped ever further aside ended up behind the Cornell box's walls): the first of
// steps to either side and up or down that is a fifth of the view away from every other light, else
// the one farthest from them.
function placedApart(position, camera, reach, others) {
  const forward = camera.target.map((v, i) => v - camera.position[i]);
  const right = [-forward[2], 0, forward[0]].map((v) => v / Math.max(Math.hypot(forward[0], forward[2]), 1e-9));
  const [low, high] = state.lastStats?.scene_bounds || [[-Infinity, -Infinity, -Infinity], [Infinity, Infinity, Infinity]];
  const inside = (p) => p.map((v, i) => {
    const margin = Number.isFinite(high[i] - low[i]) ? 0.1 * (high[i] - low[i]) : 0;
    return Math.min(Math.max(v, low[i] + margin), high[i] - margin);
  });
  const apart = (p) => Math.min(Infinity, ...others.filter((l) => l.position)
    .map((l) => Math.hypot(...l.position.map((v, i) => v - p[i]))));
  let best = inside(position);
  for (const side of [0, 1, -1, 2, -2, 3, -3]) {
    for (const height of [0, -1, 1]) {
      const p = inside(position.map((v, i) => v + 0.25 * reach * side * right[i] + (i === 1 ? 0.15 * reach * height : 0)));
      if (apart(p) >= 0.2 * reach) return p;
      if (apart(p) > apart(best)) best = p;
    }
  }
  return best;
}

// The selected light removed; the one after it (else the one before) is selected.
function removeLight() {
  if (lights.length <= 1) return;
  const next = lights.map((l) => ({ ...l }));
  const index = $("light_select").selectedIndex;
  next.splice(index, 1);
  sendLights(next, Math.min(index, next.length - 1));
}

// A new list of lights, shown at once as the pending one: a second click before its frame builds on
// it, not on the lights of the last frame (ten quick clicks on Add made three lights). A refusal
// restores the settings in force.
function sendLights(next, index) {
  send({ lights: next, light_index: index, interactive: false });
  syncLights({ ...settingsInForce(), lights: next, light_index: index }, true);
}

// The controls show the selected light of the settings in force; they are set from them when the
// scene, the selection, the number of lights or a light's type changed (not while the user moves one).
function syncLights(settings, force = false) {
  lights = settings.lights || [settings.light];
  const index = settings.light_index || 0;
  light = lights[index];
  where = { scene: settings.scene, index };
  lights.forEach((each, i) => asTyped.set(typedKey(settings.scene, i, each.type), each));
  const now = `${settings.scene}|${index}|${lights.map((l) => l.type).join(",")}`;
  syncPreset();
  if (!force && now === signature) return;
  signature = now;
  fillSelect($("light_select"), lights.map((l, i) => `${i + 1}: ${l.type}`), `${index + 1}: ${light.type}`);
  $("light_type").value = light.type;
  $("light_remove").disabled = lights.length <= 1;
  buildSliders(light);
}

// The preset select lists the scene's presets and shows the one the lights are, else "custom".
function syncPreset() {
  const names = Object.keys(presets.lights);
  const current = lights.length === 1 ? names.find((name) => sameLight(presets.lights[name], lights[0])) : undefined;
  const shown = current || CUSTOM;
  const options = [...(current ? [] : [CUSTOM]), ...names];
  if ($("light_preset").dataset.options !== options.join("|")) {
    const label = { [CUSTOM]: "custom (as set)", default: "the scene's light" };
    fillSelect($("light_preset"), options.map((name) => [name, label[name] || name]), shown);
    $("light_preset").dataset.options = options.join("|");
  }
  $("light_preset").value = shown;
}

// One slider per field of the light's type with a `slider` in the schema.
function buildSliders(shown) {
  const fields = state.hello.light_types[shown.type]?.fields || {};
  sliders = {};
  const rows = Object.entries(fields).filter(([, field]) => field.slider).map(([name, field]) => {
    const slider = makeSlider(name, field);
    slider.set(shown[name]);
    sliders[name] = slider;
    return slider.row;
  });
  $("light_sliders").replaceChildren(...rows);
}

// A slider's label: the field's name without its unit suffix, then the unit (the doc is its tooltip).
function labelOf(name, field) {
  const words = name.replace(/_deg$/, "").replaceAll("_", " ");
  const text = words.charAt(0).toUpperCase() + words.slice(1);
  const label = make("span", { id: `${PAGE_IDS[name] || name}_label` }, field.unit ? `${text} (${field.unit})` : text);
  return field.slider.scale === "log" ? [label, " ", make("span", { class: "scale" }, "log₁₀")] : [label];
}

// A range input for one field. Its position maps to the value linearly or in decades; a vec3 field
// (an RGB intensity) is one slider for its largest component that scales all three by their ratio,
// so the light keeps its colour.
function makeSlider(name, field) {
  const id = PAGE_IDS[name] || name;
  const { scale, min, max, step } = field.slider;
  const log = scale === "log";
  const toPosition = (value) => (log ? Math.log10(Math.max(value, min)) : value);
  const fromPosition = (position) => (log ? Number((10 ** position).toPrecision(3)) : position);
  const [lo, hi] = [toPosition(min), toPosition(max)];
  const input = make("input", { id, type: "range", min: lo, max: hi, step: step || (hi - lo) / SLIDER_STEPS });
  const output = make("output", { id: `${id}_out` });
  const unit = field.unit ? ` ${field.unit}` : "";
  const range = `${min} to ${max}${unit}${log ? ", logarithmic" : ""}`;
  const head = make("span", { class: "head" }, ...labelOf(name, field), " ", output);
  const row = make("label", { title: `${field.doc || name} (${range})` }, head, input);
  const value = () => fromPosition(Number(input.value));
  const show = (shown = value()) => { output.textContent = Number(Number(shown).toPrecision(4)); };
  const controls = () => {
    if (field.kind !== "vec3") return { light: withBounds({ [name]: value() }) };
    const current = light[name] || [1, 1, 1];
    const peak = Math.max(...current, 1e-12);
    return { light: { [name]: current.map((c) => Number((c * value() / peak).toPrecision(4))) } };
  };
  input.addEventListener("input", () => { show(); send(controls()); });
  const set = (current) => {
    if (current === undefined || current === null) return;
    const shown = field.kind === "vec3" ? Math.max(...current) : current;
    input.value = toPosition(shown);
    show(shown);  // the value in force, not the slider's rounded position
  };
  return { row, set, field, value };
}

// A field whose slider names another as its bound (slider.at_most: a spot's beam is at most its
// cutoff) goes with that one, so the pair stays valid: the bound moved below the field pulls the
// field down with it, the field moved past its bound pushes the bound up (a beam slider that snapped
// back without a word was read as broken).
function withBounds(fields) {
  for (const [name, slider] of Object.entries(sliders)) {
    const bound = slider.field.slider.at_most;
    if (!sliders[bound] || !(name in fields || bound in fields)) continue;
    if (name in fields) {
      fields[bound] = Math.max(sliders[bound].value(), fields[name]);
    } else {
      fields[name] = Math.min(slider.value(), fields[bound]);
    }
  }
  return fields;
}
