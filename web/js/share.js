// Shareable views: the URL's fragment holds the settings in force (scene, camera, lights, objects,
// every field); opening it sends them back, so the same frame renders again.

// The settings a URL holds: all but `light`, the selected light, which `lights` holds already.
function shareable(settings) {
  const { light, ...rest } = settings;
  return rest;
}

// The settings of the URL this page was opened with, or null.
export function sharedSettings() {
  if (!location.hash || location.hash.length < 3) return null;
  try {
    return JSON.parse(decodeURIComponent(location.hash.slice(1)));
  } catch {
    return null;
  }
}

export const on = {
  stats(stats) {  // a preview is on its way to a full frame: the URL names the full one
    if (stats.preview) return;
    const hash = "#" + encodeURIComponent(JSON.stringify(shareable(stats.settings)));
    if (hash !== location.hash) history.replaceState(null, "", hash);
  },
};
