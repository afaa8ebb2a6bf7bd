// The "Lights" panel: select, add (up to 8), remove and retype lights, and a slider for each field of
// the selected light's type that the hello's light_types schema gives a slider (intensity, cone, ...).
// Each slider sends only its own field, so the rest of the light stays as it is. Position, target and
// direction have no slider: drags set them (input.js's light_move and light_aim).
import { $, fillSelect, make } from "../dom.js";
import { showError } from "../overlay.js";
import { bind, send } from "../send.js";
import { state } from "../store.js";

const MAX_LIGHTS = 8;
const SLIDER_STEPS = 160;  // a slider without a step in the schema moves in this many steps
// The element ids of the sliders the page had before they came from the schema (the tests and users'
// scripts select them); a field not named here gets a slider with the field's name as its id.
const PAGE_IDS = { irradiance: "intensity", cutoff_deg: "cutoff", beam_deg: "beam" };

let lights = [];  // every light of the settings in force
let light = null;  // the selected one
let signature = null;  // what the controls were last set from (see syncLights)
let sliders = {};  // field name -> { field, value() } of the sliders shown

export function setup() {
  bind("light_type", () => ({ light: { type: $("light_type").value }, interactive: false }));
  bind("light_select", () => ({ light_index: $("light_select").selectedIndex }));
  $("light_add").addEventListener("click", addLight);
  $("light_remove").addEventListener("click", removeLight);
}

export const on = {
  hello(hello) {
    const types = Object.keys(hello.light_types);
    fillSelect($("light_type"), types, types[0]);
    syncLights(hello.settings, true);
  },
  stats(stats) { syncLights(stats.settings); },
};

export function restore(settings) {
  if (settings.lights) syncLights(settings, true);
}

// A new point light where the selected light is (or above the scene's centre for a sun).
function addLight() {
  const next = lights.map((l) => ({ ...l }));
  if (next.length >= MAX_LIGHTS) { showError(`at most ${MAX_LIGHTS} lights`); return; }
  const base = light && light.position ? { position: light.position, intensity: light.intensity || [1, 1, 1] } : {};
  next.push({ type: "point", ...base });
  signature = null;
  send({ lights: next, light_index: next.length - 1, interactive: false });
}

function removeLight() {
  if (lights.length <= 1) return;
  const next = lights.map((l) => ({ ...l }));
  next.splice($("light_select").selectedIndex, 1);
  signature = null;
  send({ lights: next, light_index: 0, interactive: false });
}

// The controls show the selected light of the settings in force; they are set from them when the
// scene, the selection, the number of lights or a light's type changed (not while the user moves one).
function syncLights(settings, force = false) {
  lights = settings.lights || [settings.light];
  const index = settings.light_index || 0;
  light = lights[index];
  const now = `${settings.scene}|${index}|${lights.map((l) => l.type).join(",")}`;
  if (!force && now === signature) return;
  signature = now;
  fillSelect($("light_select"), lights.map((l, i) => `${i + 1}: ${l.type}`), `${index + 1}: ${light.type}`);
  $("light_type").value = light.type;
  $("light_remove").disabled = lights.length <= 1;
  buildSliders(light);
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
  return field.unit ? `${text} (${field.unit})` : text;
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
  const row = make("label", { title: field.doc || "" }, make("span", { id: `${id}_label` }, labelOf(name, field)),
    " ", output, input);
  const value = () => fromPosition(Number(input.value));
  const show = () => { output.textContent = value(); };
  const controls = () => {
    if (field.kind !== "vec3") return { light: withBounds({ [name]: value() }) };
    const current = light[name] || [1, 1, 1];
    const peak = Math.max(...current, 1e-12);
    return { light: { [name]: current.map((c) => Number((c * value() / peak).toPrecision(4))) } };
  };
  input.addEventListener("input", () => { show(); send(controls()); });
  const set = (current) => {
    if (current === undefined || current === null) return;
    input.value = toPosition(field.kind === "vec3" ? Math.max(...current) : current);
    show();
  };
  return { row, set, field, value };
}

// A field whose slider names another as its bound (slider.at_most: a spot's beam is at most its
// cutoff) goes with that one, clamped to it: moving either slider keeps the pair valid.
function withBounds(fields) {
  for (const [name, slider] of Object.entries(sliders)) {
    const bound = slider.field.slider.at_most;
    if (!sliders[bound] || !(name in fields || bound in fields)) continue;
    fields[bound] = sliders[bound].value();
    fields[name] = Math.min(slider.value(), fields[bound]);
  }
  return fields;
}
