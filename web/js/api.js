// The REST calls of the page: the screenshot (POST /api/render) and the error view (POST /api/compare),
// both for the current view.
import { $ } from "./dom.js";
import { showError } from "./overlay.js";
import { settingsInForce, state } from "./store.js";

// The request of the current view, for the REST endpoints: the settings in force, every light.
export function currentRequest() {
  const { quality, max_samples, light, light_index, lights, ...body } = settingsInForce();
  if (lights && lights.length > 1) body.lights = lights; else if (lights) body.light = lights[0];
  return body;
}

// POST a JSON body; the reply, or an Error with the server's first message.
async function post(path, body) {
  const reply = await fetch(path, {
    method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify(body),
  });
  if (!reply.ok) throw new Error((await reply.json()).detail?.[0]?.msg || reply.status);
  return reply;
}

// The false-colour error image of `body`'s view against its reference (`image`: final, direct or
// indirect), as an ImageBitmap.
export async function fetchErrorView(body, image) {
  const reply = await post(`/api/compare?image=${image}`, body);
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
  $("screenshot").disabled = true;
  try {
    const blob = await (await post("/api/render", body)).blob();
    state.lastScreenshot = { size: blob.size, type: blob.type, samples: body.samples, width: body.width };
    const link = document.createElement("a");
    link.href = URL.createObjectURL(blob);
    link.download = `ism-${body.view || "final"}-${body.samples}spp-${Date.now()}.png`;
    link.click();
    setTimeout(() => URL.revokeObjectURL(link.href), 1000);
  } catch (error) {
    showError(`screenshot: ${error.message}`);
  } finally {
    $("screenshot").disabled = false;
  }
}
