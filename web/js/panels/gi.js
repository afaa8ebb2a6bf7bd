// The "Global illumination" panel: compare with another method or the error view, measure against
// the reference (a job with its estimate and Cancel, until the stream says it is ready or failed), the
// samples a still view accumulates, the bounces, and the VPL and ISM settings (points, size, and the
// triangles drawn exactly).
// The sliders are exponents (marked log₂ / log₁₀): 2^n VPLs, 10^x points, 2^n points per ISM, 2^n samples.
import { setCompareMode } from "../compare.js";
import { $, fillSelect, make } from "../dom.js";
import { endJob, isRunning, startJob } from "../jobs.js";
import { bind, send } from "../send.js";
import { setting, state } from "../store.js";

const vplCount = () => 2 ** Number($("vpl_count").value);
const pointCount = () => Math.round(10 ** Number($("point_count").value) / 1000) * 1000;
const pointsPerIsm = () => Math.min(2 ** Number($("points_per_ism").value), pointCount());
const maxSamples = () => 2 ** Number($("max_samples").value);

export function setup() {
  $("compare_mode").addEventListener("change", () => setCompareMode($("compare_mode").value));
  $("reference").addEventListener("click", () => send({ reference: true, interactive: false }));
  bind("max_samples", () => ({ max_samples: maxSamples() }), showOutputs);
  bind("bounces", () => ({ bounces: Number($("bounces").value) }));
  bind("vpl_sampling", () => ({ vpl_sampling: $("vpl_sampling").value }));
  bind("vpl_count", () => ({ vpl_count: vplCount() }), showOutputs);
  bind("point_count", () => ({ point_count: pointCount(), points_per_ism: pointsPerIsm() }), showOutputs);
  bind("points_per_ism", () => ({ points_per_ism: pointsPerIsm() }), showOutputs);
  bind("ism_size", () => ({ ism_size: Number($("ism_size").value) }));
  bind("ism_triangles", () => ({ ism_triangles: Number($("ism_triangles").value) }));
  showOutputs();
}

// A select set to a value it may not list yet (a shared URL's own count): that value becomes an option.
function restoreOption(id, value) {
  const select = $(id);
  if (![...select.options].some((option) => Number(option.value) === Number(value))) {
    select.append(make("option", { value: String(value) }, String(value)));
  }
  select.value = String(value);
}

function showOutputs() {
  $("vpl_count_out").textContent = vplCount();
  $("point_count_out").textContent = pointCount().toLocaleString();
  $("points_per_ism_out").textContent = pointsPerIsm();
  $("max_samples_out").textContent = maxSamples();
}

// What a new stream starts with.
export function controls() {
  // Points per ISM left at the page's own default (2^11) is the renderer's default (min(points, 2048)):
  // not sent, so an untouched page's URL does not name it.
  const ppi = $("points_per_ism");
  const own = ppi.value === ppi.defaultValue && 2 ** Number(ppi.value) <= pointCount();
  return { vpl_count: vplCount(), point_count: pointCount(), ...(own ? {} : { points_per_ism: pointsPerIsm() }),
    ism_size: Number($("ism_size").value), ism_triangles: Number($("ism_triangles").value) };
}

// The panel from settings: with a `source` (a shared URL, a refusal, a cancel, a settled frame) the
// settings in force, where a field the stream does not report is at its default, so a refused value
// the user set goes back to the one in force; without (the hello's stream defaults) only those given.
export function restore(settings, source) {
  const value = (name) => (source ? setting(settings, name) : settings[name]);
  const vpls = value("vpl_count"), points = value("point_count"), samples = value("max_samples");
  if (vpls) $("vpl_count").value = Math.round(Math.log2(vpls));
  if (points) $("point_count").value = Math.log10(points).toFixed(1);
  const perIsm = value("points_per_ism");
  const slider = $("points_per_ism");
  if (perIsm) {
    // Points per ISM at most the points: a count the points cut down keeps the slider where the user
    // put it (the output shows the count in force), so more points give it back.
    const cut = points && perIsm >= points && 2 ** Number(slider.value) > points;
    if (!cut) slider.value = Math.round(Math.log2(perIsm));
  } else if (source) {
    slider.value = slider.defaultValue;  // not set: the renderer's own, min(points, 2048)
  }
  const ismSize = value("ism_size"), triangles = value("ism_triangles"), bounces = value("bounces");
  if (samples) $("max_samples").value = Math.round(Math.log2(samples));
  if (ismSize) $("ism_size").value = ismSize;
  if (triangles !== undefined && triangles !== null) restoreOption("ism_triangles", triangles);
  if (bounces) $("bounces").value = bounces;
  const sampling = value("vpl_sampling");
  if (sampling) $("vpl_sampling").value = sampling;
  showOutputs();
}

// The controls of fields the method in force does not use (the catalogue's `ignores`: rsm splats no
// points, the reference uses no VPLs) are disabled, saying so, so the panel does not offer what does nothing.
function showUsed(settings) {
  const name = setting(settings, "method");
  const described = (state.hello?.methods || []).find((m) => m.name === name) || {};
  const ignores = new Set(described.ignores || []);
  for (const input of document.querySelectorAll("#section_gi [data-field]")) {
    const unused = ignores.has(input.dataset.field);
    input.disabled = unused;
    const label = input.closest("label");
    if (!label) continue;
    label.classList.toggle("unused", unused);
    if (unused) label.dataset.unusedBy = `not used by ${name}`; else delete label.dataset.unusedBy;
  }
  // ism_size sizes the method's visibility maps: ISMs, or ir's exact shadow maps (the catalogue's map_name).
  $("ism_size_name").textContent = described.map_name || "ISM";  // (unused by rsm and the reference)
  // A path-traced view accumulates up to reference_spp samples per pixel, not max_samples frames.
  const traced = described.kind === "path_traced";
  const samples = $("max_samples");
  samples.disabled = traced;
  const label = samples.closest("label");
  label.classList.toggle("unused", traced);
  if (traced) label.dataset.unusedBy = `${name} accumulates ${setting(settings, "reference_spp")} spp (reference_spp)`;
  else delete label.dataset.unusedBy;
  // Comparing a method with itself shows nothing: the method in force is no choice (a comparison
  // already running with it stays selected).
  for (const option of $("compare_mode").options) {
    if ("method" in option.dataset) option.disabled = option.value === name && !option.selected;
  }
}

export const on = {
  stats(stats) { if (!stats.preview) showUsed(stats.settings); },
  started(message) {  // the stream path-traces the view for the metrics: tens of seconds
    if (message.job !== "reference") return;
    state.measuringScene = state.lastStats?.settings.scene ?? null;  // its row says so, not "measure again"
    startJob("reference", { label: `measuring against the reference (${message.width}x${message.height}, ` +
      `${message.reference_spp} spp)`, trigger: "reference", estimateS: message.estimate_s,
    cancel: () => send({ reference: false }) });
  },
  reference(message) {
    endJob("reference", message.status === "failed" ? message.message : null);
    // Later views of the scene measured without one say so; another scene's do not (nothing was measured
    // there). A measurement cancelled or failed leaves the last one's scene as it was.
    if (message.status === "ready") state.measuredScene = state.measuringScene;
    state.measuringScene = null;
  },
  closed() {  // a measurement runs on its stream: it ended with it, and its row must not tick on
    if (isRunning("reference")) endJob("reference", "the stream closed before it finished; measure again");
    state.measuringScene = null;
  },
  hello(hello) {
    // The VPL sampling modes are the request field's choices, with words for people where the page has them.
    const sampling = hello.fields?.vpl_sampling;
    const words = { flux: "equal flux", view: "toward the view" };
    if (sampling?.choices) {
      fillSelect($("vpl_sampling"), sampling.choices.map((c) => [c, words[c] || c]),
        hello.settings.vpl_sampling || sampling.default);
    }
    // Every method can be compared with: its options go between "nothing" and the error view.
    const select = $("compare_mode");
    for (const option of [...select.options]) if (option.dataset.method) option.remove();
    const errorView = select.querySelector('option[value="error"]');
    for (const method of hello.methods) {
      select.insertBefore(make("option", { value: method.name, "data-method": "" }, method.name), errorView);
    }
    // The server's defaults for a new stream (its operator's ISM_STREAM_VPL_COUNT, ISM_MAX_SAMPLES):
    // the sliders start there, else the page's first message would override them.
    const { max_samples, vpl_count } = hello.settings;
    restore({ max_samples, vpl_count });
    showUsed(hello.settings);
  },
};
