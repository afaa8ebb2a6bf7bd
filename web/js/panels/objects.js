// The "Objects" panel: the selected object (the stream's `object`: a click on the frame picks the one
// under the mouse, the select chooses one; the frame outlines it), its turn about the vertical and "Put
// back". Dragging it along the floor is input.js's object_move.
import { $, fillSelect } from "../dom.js";
import { bind, send } from "../send.js";
import { settingsInForce, state } from "../store.js";

const NONE = "";  // the select's value for no object selected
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
  bind("object_select", () => ({ object: selected() || null }), () => showSelected(selected()));
  $("object_reset").addEventListener("click", () => send({ objects: { [selected()]: {} }, interactive: false }));
  showSelected(NONE);
}

function showOutputs() {
  $("object_turn_out").textContent = $("object_turn").value;
}

export const on = {
  hello(hello) { syncObjects(hello.scene_objects, hello.settings); },
  stats(stats) { syncObjects(stats.scene_objects, null); },
  picked(message) {  // the object under a click, now the selected one (a ray cast on the server)
    state.picked = message.object;
    showSelected(message.object || NONE);
  },
};

export function restore(settings) {
  if ("object" in settings) syncObjects(null, settings);
}

// The select lists the scene's objects (and "none"); with `settings`, it shows their selection and turn.
function syncObjects(names, settings) {
  if (names) {
    const key = names.join("|");
    if (key !== objectNames) {
      objectNames = key;
      fillSelect($("object_select"), [[NONE, "— none: click the frame —"], ...names], selected());
    }
  }
  if (settings) showSelected(settings.object || NONE, settings.objects);
}

function showSelected(name, objects = settingsInForce().objects) {
  if ([...$("object_select").options].some((o) => o.value === name)) $("object_select").value = name;
  const none = !selected();
  $("object_turn").disabled = none;
  $("object_reset").disabled = none;
  $("picked").textContent = none ? "click the frame to pick one" : `selected: ${name}`;
  const transform = (objects || {})[name] || {};
  if (!turning) $("object_turn").value = (transform.rotate_deg || [0, 0, 0])[1];
  showOutputs();
}
