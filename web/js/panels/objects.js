// The "Objects" panel: the selected object (a click on the frame picks the one under the mouse), its
// turn about the vertical and "Put back". Dragging it along the floor is input.js's object_move.
import { $, fillSelect } from "../dom.js";
import { bind, send } from "../send.js";
import { settingsInForce, state } from "../store.js";

let objectNames = null;  // the scene's movable objects, as last listed
let turning = false;  // the turn slider is held: frames do not move it back

const selected = () => $("object_select").value;
const transformOf = (name) => (settingsInForce().objects || {})[name] || {};

export function setup() {
  // The turn sends the object's whole transform: its move is kept.
  bind("object_turn", () => ({ objects: { [selected()]: {
    ...transformOf(selected()), rotate_deg: [0, Number($("object_turn").value), 0] } } }), showOutputs);
  $("object_turn").addEventListener("pointerdown", () => { turning = true; });
  $("object_turn").addEventListener("pointerup", () => { turning = false; });
  $("object_select").addEventListener("change", () => syncObjects(state.lastStats?.scene_objects));
  $("object_reset").addEventListener("click", () => send({ objects: { [selected()]: {} }, interactive: false }));
  showOutputs();
}

function showOutputs() {
  $("object_turn_out").textContent = $("object_turn").value;
}

export const on = {
  hello(hello) { syncObjects(hello.scene_objects, hello.settings.objects); },
  stats(stats) { syncObjects(stats.scene_objects, stats.settings.objects); },
  picked(message) {  // the object under a click (ray cast on the server)
    state.picked = message.object;
    if (!message.object) return;
    $("object_select").value = message.object;
    syncObjects(state.lastStats?.scene_objects);
    $("picked").textContent = `selected: ${message.object}`;
  },
};

function syncObjects(names, objects = settingsInForce().objects) {
  if (!names) return;
  const key = names.join("|");
  if (key !== objectNames) {
    objectNames = key;
    fillSelect($("object_select"), names, names.includes("tall_block") ? "tall_block" : names[0]);
  }
  const transform = (objects || {})[selected()] || {};
  if (!turning) $("object_turn").value = (transform.rotate_deg || [0, 0, 0])[1];
  showOutputs();
}
