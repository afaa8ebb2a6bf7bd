// The VPL atlas views (the hello's atlas_views: ism.raw, ism.filled, ir.depth) made readable: over the
// whole atlas, its tile grid and each tile's index (the VPL it belongs to), and a click on a tile zooms
// to that tile alone (the request's `ism_tile`: the server shows its texels enlarged, never blended
// with their neighbours); over a zoomed tile, its index, and a click goes back to the whole atlas. The
// tiles are laid out as the renderer lays them (common.glsl's atlasTileOrigin): row by row from the
// atlas' bottom left.
import { setting, state } from "./store.js";

const MIN_LABEL_PIXELS = 40;  // a tile smaller than this on screen gets no index of its own (of 400)

export const isAtlasView = (view) => (state.hello?.atlas_views || []).includes(view);

// The atlas of a frame's stats: its tiles (VPLs of every generation), columns and rows.
function atlasOf(stats) {
  const tiles = (stats.vpl_count || 1) * (stats.bounces || 1);
  const columns = Math.floor(Math.sqrt(tiles - 1)) + 1;
  return { tiles, columns, rows: Math.ceil(tiles / columns) };
}

// The tile under a point of the frame (fractions from its top left), or null off the tiles.
export function tileAt(stats, [x, y]) {
  const { tiles, columns, rows } = atlasOf(stats);
  const column = Math.floor(x * columns);
  const row = Math.floor((1 - y) * rows);  // counted from the bottom
  const tile = row * columns + column;
  return column >= 0 && column < columns && row >= 0 && row < rows && tile < tiles ? tile : null;
}

// What a click at `point` sends in an atlas view, or null when the frame is not an atlas.
export function atlasClick(stats, point) {
  if (!stats || !isAtlasView(setting(stats.settings, "view"))) return null;
  if ((stats.ism_tile ?? -1) >= 0) return { ism_tile: -1 };
  const tile = tileAt(stats, point);
  return tile === null ? null : { ism_tile: tile };
}

// Draw the grid and indices (or the zoomed tile's label) on the marks canvas; true if it was an atlas.
export function drawAtlas(context, stats, width, height) {
  if (!isAtlasView(setting(stats.settings, "view"))) return false;
  const px = width / 400;
  context.font = `${Math.round(8 * px)}px ui-monospace, monospace`;
  context.textBaseline = "top";
  const { tiles, columns, rows } = atlasOf(stats);
  if ((stats.ism_tile ?? -1) >= 0) {
    const text = `VPL ${stats.ism_tile} of ${tiles} · click: the whole atlas`;
    // Right-aligned, under the overlay's lines (its first line reaches across a small frame).
    label(context, text, width - context.measureText(text).width - 8 * px, belowOverlay(context.canvas, height) + 4 * px, px);
    return true;
  }
  const [tileW, tileH] = [width / columns, height / rows];
  context.strokeStyle = "#4fd8";
  context.lineWidth = Math.max(1, px / 2);
  context.beginPath();
  for (let c = 1; c < columns; c += 1) { context.moveTo(c * tileW, 0); context.lineTo(c * tileW, height); }
  for (let r = 1; r < rows; r += 1) { context.moveTo(0, r * tileH); context.lineTo(width, r * tileH); }
  context.stroke();
  // Every tile's index where tiles are big enough, else every k-th row and column's.
  const every = Math.max(1, Math.ceil((MIN_LABEL_PIXELS * px) / Math.min(tileW, tileH)));
  for (let tile = 0; tile < tiles; tile += 1) {
    const [column, row] = [tile % columns, Math.floor(tile / columns)];
    if (column % every || row % every) continue;
    label(context, String(tile), column * tileW + 2 * px, height - (row + 1) * tileH + 2 * px, px);
  }
  return true;
}

// The overlay's bottom edge in the canvas's pixels (0 without one).
function belowOverlay(canvas, height) {
  const overlay = document.getElementById("overlay");
  const box = canvas.getBoundingClientRect();
  if (!overlay || !box.height) return 0;
  return Math.max(0, (overlay.getBoundingClientRect().bottom - box.top) * (height / box.height));
}

function label(context, text, x, y, px) {
  const w = context.measureText(text).width;
  context.fillStyle = "#000a";
  context.fillRect(x - px, y - px, w + 2 * px, 10 * px);
  context.fillStyle = "#4fd";
  context.fillText(text, x, y);
}
