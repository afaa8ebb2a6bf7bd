// The help over the frame: H or ? (or the Help button) shows it, Escape or its × closes it. It lies
// over the frame without taking its clicks and drags, unless it is cut off (a short window): then it
// takes them, so the wheel scrolls it instead of zooming. The gestures it lists are the device's
// (mouse or touch, by CSS).
import { $ } from "./dom.js";

function fitHelp() {
  const help = $("help");
  help.classList.toggle("scrolls", !help.hidden && help.scrollHeight > help.clientHeight + 1);
}

export function setup() {
  new ResizeObserver(fitHelp).observe($("help"));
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
  fitHelp();
}
