// The REST calls of the page: the screenshot (POST /api/render) and the error view (POST /api/compare),
// both for the current view, as jobs that show their time and can be cancelled; a failure shows the
// server's reason.
import { isAtlasView } from "./atlas.js";
import { $ } from "./dom.js";
import { endJob, startJob } from "./jobs.js";
import { displayFields, settingsInForce, state } from "./store.js";

// The request of the current view, for the REST endpoints: the settings in force, every light; an atlas
// tile only in an atlas view (the stream keeps the choice for a return to the atlas, REST refuses it).
export function currentRequest() {
  const { quality, max_samples, light, light_index, lights, object, ...body } = settingsInForce();
  if (lights && lights.length > 1) body.lights = lights; else if (lights) body.light = lights[0];
  if (!isAtlasView(body.view)) delete body.ism_tile;
  return body;
}

// What a view is, for telling whether an image of it is still the current view: everything but how it
// is shown (the display fields, the JPEG quality) and the selection.
export function viewKey(settings) {
  const { quality, object, light_index, light, max_samples, ...view } = settings;
  for (const name of displayFields()) delete view[name];
  return JSON.stringify(view);
}

// The server's reason for a failed reply: FastAPI's detail (a string, or a list of errors with msg).
async function reasonOf(reply) {
  try {
    const { detail } = await reply.json();
    if (typeof detail === "string") return detail;
    if (Array.isArray(detail) && detail[0]) return [detail[0].loc?.join("."), detail[0].msg].filter(Boolean).join(": ");
  } catch { /* not JSON */ }
  return `${reply.status} ${reply.statusText}`.trim();
}

// POST a JSON body; the reply, or an Error with the server's reason.
async function post(path, body, signal = undefined) {
  const reply = await fetch(path, {
    method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify(body), signal,
  });
  if (!reply.ok) throw new Error(await reasonOf(reply));
  return reply;
}

// The error image of `body`'s view against its reference (`image`: final, direct or indirect; `error`:
// "relative", the false-colour relative error, or "flip", the HDR-FLIP map), as an ImageBitmap.
export async function fetchErrorView(body, image, error, signal) {
  const reply = await post(`/api/compare?image=${image}&error=${error}`, body, signal);
  return createImageBitmap(await reply.blob());
}

export function setup() {
  $("screenshot").addEventListener("click", screenshot);
}

// A lossless PNG of the current view at full resolution with the samples the view has accumulated.
async function screenshot() {
  const stats = state.lastStats;
  const samples = Math.max(1, stats && !stats.preview ? stats.samples : 1);
  const body = { ...currentRequest(), format: "png", samples };
  const abort = new AbortController();
  startJob("screenshot", { label: `screenshot (${body.width}x${body.height}, ${samples} samples)`, trigger: "screenshot",
    cancel: () => abort.abort() });
  try {
    const blob = await (await post("/api/render", body, abort.signal)).blob();
    endJob("screenshot");
    state.lastScreenshot = { size: blob.size, type: blob.type, samples: body.samples, width: body.width };
    const link = document.createElement("a");
    link.href = URL.createObjectURL(blob);
    link.download = `ism-${body.view || "final"}-${body.samples}spp-${Date.now()}.png`;
    link.click();
    setTimeout(() => URL.revokeObjectURL(link.href), 1000);
  } catch (error) {
    endJob("screenshot", abort.signal.aborted ? null : error.message);
  }
}
