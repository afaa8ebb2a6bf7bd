// What the user manipulates, drawn over the frame from the camera the stats report: each light (a spot's
// position, axis and cone at its target; a point light's position; a sun's direction, as an arrow onto
// the camera's target), numbered as in the Lights panel, the selected one ringed; and the selected
// object's box as drawn (the stream's `outline`, from its geometry). The projection is the renderer's:
// a look-at camera and a perspective of fov_y over the frame's aspect. Over an ISM atlas view, its tile
// index instead (atlas.js).
import { drawAtlas } from "./atlas.js";
import { $ } from "./dom.js";
import { setting, state } from "./store.js";

const CONE_SEGMENTS = 32;
const CONE_AT = 0.25;  // where along a spot's axis its cone's edge is drawn
const BOX_EDGES = [[0, 1], [2, 3], [4, 5], [6, 7], [0, 2], [1, 3], [4, 6], [5, 7], [0, 4], [1, 5], [2, 6], [3, 7]];
const sub = (a, b) => a.map((v, i) => v - b[i]);
const add = (a, b) => a.map((v, i) => v + b[i]);
const scale = (a, s) => a.map((v) => v * s);
const dot = (a, b) => a.reduce((sum, v, i) => sum + v * b[i], 0);
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const unit = (a) => scale(a, 1 / Math.max(Math.hypot(...a), 1e-12));

let lastStats = null;

export function setup() {
  // The marks' own box too: hidden (O) it is 0 x 0, so frames meanwhile draw nothing, and shown again
  // it must redraw (a finished accumulation sends no frame).
  const observer = new ResizeObserver(() => draw(lastStats));
  for (const id of ["view", "marks"]) observer.observe($(id));
}

// The marks of the last frame again: a stale error view (which they give way to) was closed.
export function redraw() { draw(lastStats); }

export const on = {
  stats(stats) { draw(stats); },
  picked(message) {  // the selection shows at once, before the frame that reports it
    if (lastStats) draw({ ...lastStats, outline: message.outline });
  },
};

// A projector for the frame's camera: world point -> [x, y] in canvas pixels, or null behind the eye.
export function projector(camera, width, height) {
  const eye = camera.position;
  const forward = unit(sub(camera.target, eye));
  const right = unit(cross(forward, camera.up || [0, 1, 0]));
  const up = cross(right, forward);
  const half = Math.tan((camera.fov_y * Math.PI) / 360);
  const aspect = width / height;
  return (point) => {
    const d = sub(point, eye);
    const depth = dot(d, forward);
    if (depth <= 1e-4) return null;
    const x = dot(d, right) / (depth * half * aspect);
    const y = dot(d, up) / (depth * half);
    return [((x + 1) / 2) * width, ((1 - y) / 2) * height];
  };
}

function draw(stats) {
  lastStats = stats;
  const canvas = $("marks");
  const width = Math.round(canvas.clientWidth * (window.devicePixelRatio || 1));
  const height = Math.round(canvas.clientHeight * (window.devicePixelRatio || 1));
  if (canvas.width !== width || canvas.height !== height) Object.assign(canvas, { width, height });
  const context = canvas.getContext("2d");
  context.clearRect(0, 0, width, height);
  if (!stats || !stats.settings.camera || !width) return;
  const { settings } = stats;
  if (drawAtlas(context, stats, width, height)) return;
  if (!(state.hello?.camera_views || []).includes(setting(settings, "view"))) return;  // a light's map, an atlas
  if (!$("stale").hidden) return;  // an error view of an earlier camera covers the frame: no marks of this one
  const project = projector(settings.camera, width, height);
  const px = width / 400;  // line widths and sizes follow the canvas
  context.lineWidth = Math.max(1, px);
  if (stats.outline) drawBox(context, project, stats.outline);
  const labels = [];  // the number labels drawn so far: a light near another puts its number beside
  (settings.lights || []).forEach((light, index) => {
    drawLight(context, project, settings.camera, light, index, index === (settings.light_index || 0), px, labels);
  });
}

// Where a light's number goes: up right of its mark, else the first of the other corners and further
// out that no earlier number overlaps (two lights seen close together read "3 2", not "32").
export function labelSpot(at, size, px, labels) {
  const [right, left, up, down] = [10 * px, -10 * px - 0.7 * size, -8 * px, 8 * px + size];
  const offsets = [[right, up], [left, up], [right, down], [left, down]];
  const candidates = [1, 2, 3].flatMap((ring) => offsets.map(([x, y]) => [at[0] + ring * x, at[1] + ring * y]));
  const free = candidates.find(([x, y]) => labels.every(([lx, ly]) => Math.abs(lx - x) > 0.8 * size || Math.abs(ly - y) > size));
  const spot = free || candidates[0];
  labels.push(spot);
  return spot;
}

function drawBox(context, project, corners) {
  const points = corners.map(project);
  context.strokeStyle = "#4fd";
  context.setLineDash([]);
  context.beginPath();
  for (const [a, b] of BOX_EDGES) {
    if (!points[a] || !points[b]) continue;
    context.moveTo(...points[a]);
    context.lineTo(...points[b]);
  }
  context.stroke();
}

function drawLight(context, project, camera, light, index, selected, px, labels = []) {
  context.strokeStyle = context.fillStyle = selected ? "#ffd54a" : "#ffd54acc";
  context.setLineDash([]);
  let at = null;
  if (light.type === "directional") {  // an arrow along the light's travel, onto the camera's target
    const tip = camera.target;
    // Shorter where its tail would leave the frame or sit under the overlay's top lines (~12% down).
    const height = context.canvas.height;
    const inside = (p) => p && p[0] >= 0 && p[0] <= context.canvas.width && p[1] >= 0.12 * height && p[1] <= height;
    let reach = 0.3 * Math.hypot(...sub(camera.target, camera.position));
    at = project(sub(tip, scale(unit(light.direction), reach)));
    for (let tries = 0; tries < 4 && !inside(at); tries += 1) {
      reach /= 2;
      at = project(sub(tip, scale(unit(light.direction), reach)));
    }
    const end = project(tip);
    if (at && end) arrow(context, at, end, 8 * px);
  } else if (light.position) {
    at = project(light.position);
    if (light.type !== "point" && light.target) {
      const target = project(light.target);
      if (at && target) line(context, at, target, [4 * px, 3 * px]);
      cone(context, project, light);
    } else if (at) {  // a point light: rays all round
      for (let k = 0; k < 8; k += 1) {
        const angle = (k * Math.PI) / 4;
        line(context, [at[0] + 7 * px * Math.cos(angle), at[1] + 7 * px * Math.sin(angle)],
          [at[0] + 11 * px * Math.cos(angle), at[1] + 11 * px * Math.sin(angle)]);
      }
    }
  }
  if (!at) return;
  context.beginPath();
  context.arc(at[0], at[1], 5 * px, 0, 2 * Math.PI);
  context.fill();
  if (selected) {
    context.beginPath();
    context.arc(at[0], at[1], 9 * px, 0, 2 * Math.PI);
    context.stroke();
  }
  const size = Math.round(11 * px);
  context.font = `${size}px ui-monospace, monospace`;
  context.fillText(String(index + 1), ...labelSpot(at, size, px, labels));
}

// A spot's cone: its edge (cutoff_deg) a quarter of the way to its target, and two of its sides.
function cone(context, project, light) {
  const axis = scale(sub(light.target, light.position), CONE_AT);
  const length = Math.hypot(...axis);
  const radius = length * Math.tan(((light.cutoff_deg || 0) * Math.PI) / 180);
  const centre = add(light.position, axis);
  const u = unit(cross(axis, Math.abs(axis[1]) < 0.9 * length ? [0, 1, 0] : [1, 0, 0]));
  const v = unit(cross(axis, u));
  const points = [];
  for (let k = 0; k <= CONE_SEGMENTS; k += 1) {
    const angle = (2 * Math.PI * k) / CONE_SEGMENTS;
    points.push(project(add(centre, add(scale(u, radius * Math.cos(angle)), scale(v, radius * Math.sin(angle))))));
  }
  const apex = project(light.position);
  for (const k of [0, CONE_SEGMENTS / 2]) if (apex && points[k]) line(context, apex, points[k]);
  context.setLineDash([3, 3]);
  context.beginPath();
  points.forEach((p, k) => { if (p) context[k && points[k - 1] ? "lineTo" : "moveTo"](...p); });
  context.stroke();
  context.setLineDash([]);
}

function line(context, from, to, dash = []) {
  context.setLineDash(dash);
  context.beginPath();
  context.moveTo(...from);
  context.lineTo(...to);
  context.stroke();
  context.setLineDash([]);
}

function arrow(context, from, to, head) {
  line(context, from, to);
  const angle = Math.atan2(to[1] - from[1], to[0] - from[0]);
  context.beginPath();
  context.moveTo(...to);
  context.lineTo(to[0] - head * Math.cos(angle - 0.4), to[1] - head * Math.sin(angle - 0.4));
  context.lineTo(to[0] - head * Math.cos(angle + 0.4), to[1] - head * Math.sin(angle + 0.4));
  context.closePath();
  context.fill();
}
