// The "Stream" panel: how the frames travel (the JPEG quality).
import { $ } from "../dom.js";
import { bind } from "../send.js";

export function setup() {
  bind("quality", () => ({ quality: Number($("quality").value) }), showOutputs);
  showOutputs();
}

function showOutputs() {
  $("quality_out").textContent = $("quality").value;
}

// What a new stream starts with.
export function controls() {
  return { quality: Number($("quality").value) };
}

export function restore(settings) {
  if (settings.quality !== undefined && settings.quality !== null) $("quality").value = settings.quality;
  showOutputs();
}
