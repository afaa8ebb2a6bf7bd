// The contrast stretch of a still buffer view (the "Stretch contrast" checkbox): each pixel's value (its
// largest channel) mapped linearly from the frame's 1st to its 99th percentile onto 0..255, all its
// channels scaled alike, so hues stay while a depth atlas whose values sit in a narrow band (the filled
// ISMs) or a dim flux buffer shows its structure. The order of values, and so the legend's reading,
// stays; a frame of enough contrast already is left as it is. `marker`: the frame is grey but for one
// marker colour, pure red (an ISM atlas's holes and empty tiles, shaders/present.frag), which stays as
// it is and counts for no percentile (it lay below the depths' band and came out black, "far").
const LOW = 0.01;
const HIGH = 0.99;
const ENOUGH = 160;  // a frame whose values already span this much is left alone (the VPL overlay's dots)

const isMarker = (data, i) => data[i] > 0 && data[i + 1] === 0 && data[i + 2] === 0;

export function stretchContrast(context, { marker = false } = {}) {
  const { width, height } = context.canvas;
  if (!width || !height) return;
  const image = context.getImageData(0, 0, width, height);
  const data = image.data;
  const histogram = new Uint32Array(256);
  let pixels = 0;
  for (let i = 0; i < data.length; i += 4) {
    if (marker && isMarker(data, i)) continue;
    histogram[Math.max(data[i], data[i + 1], data[i + 2])] += 1;
    pixels += 1;
  }
  const [lo, hi] = [percentile(histogram, pixels * LOW), percentile(histogram, pixels * HIGH)];
  if (hi - lo < 2 || hi - lo > ENOUGH) return;
  const gain = new Float32Array(256);  // value -> the factor its pixel's channels are scaled by
  for (let v = 1; v < 256; v += 1) gain[v] = Math.min(Math.max((v - lo) / (hi - lo), 0), 1) * 255 / v;
  for (let i = 0; i < data.length; i += 4) {
    if (marker && isMarker(data, i)) continue;
    const g = gain[Math.max(data[i], data[i + 1], data[i + 2])];
    data[i] *= g;
    data[i + 1] *= g;
    data[i + 2] *= g;
  }
  context.putImageData(image, 0, 0);
}

function percentile(histogram, rank) {
  let seen = 0;
  for (let v = 0; v < 256; v += 1) {
    seen += histogram[v];
    if (seen > rank) return v;
  }
  return 255;
}
