// The help over the frame: H or ? (or the Help button) shows it, Escape or its × closes it. It lies
// over the frame without taking its clicks and drags; the gestures it lists are the device's (mouse or
// touch, by CSS).
import { $ } from "./dom.js";

export function setup() {
  $("help_toggle").addEventListener("click", () => showHelp($("help").hidden));
  $("help_close").addEventListener("click", () => showHelp(false));
  document.addEventListener("keydown", (event) => {
    if (event.key === "Escape" && !$("help").hidden) {
      showHelp(false);
      event.preventDefault();
    }
  });
}

export function showHelp(shown) {
  $("help").hidden = !shown;
  $("help_toggle").textContent = shown ? "Close help" : "Help";
}
