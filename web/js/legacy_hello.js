// TEMPORARY (until the server's hello carries methods, legends and light_types): what the page had
// hard-coded, in the hello's new shape. Deleted once the server sends them.
const LEGENDS = {
  final: "final: direct + indirect radiance, W/(sr m²), with the exposure and tone map",
  direct: "direct light only (global illumination off)",
  indirect: "indirect light only: every bounce, from the VPLs",
  "gbuffer.position": "G-buffer position: RGB = x, y, z across the scene's box",
  "gbuffer.normal": "G-buffer normal: RGB = n × 0.5 + 0.5",
  "gbuffer.albedo": "G-buffer albedo, linear RGB",
  "gbuffer.depth": "distance from the eye: white near, black far",
  "shadow.depth": "shadow maps, one tile per light view (a point light has 6): distance from the light, white near, black far",
  "rsm.position": "RSM position, one tile per light view: RGB = x, y, z across the scene's box",
  "rsm.normal": "RSM normal: RGB = n × 0.5 + 0.5",
  "rsm.flux": "RSM reflected flux per texel, 1 = the brightest texel a light can give",
  "vpl.positions": "the VPLs as dots over the frame (later bounces too)",
  "ism.raw": "ISM atlas as splatted, one tile per VPL: depth white near, black far; dark red = holes",
  "ism.filled": "ISM atlas after pull-push: holes filled from coarser levels; dark red = tiles left empty",
  "ir.depth": "exact paraboloid shadow maps of the VPLs (method ir): white near, black far",
};
const DESCRIPTIONS = { ism: "imperfect shadow maps", ir: "exact shadow maps", rsm: "no indirect visibility",
  reference: "Mitsuba 3" };
const intensity = { kind: "vec3", doc: "radiant intensity", unit: "W/sr", lo: 0, hi: 1e6,
  slider: { scale: "log", min: 0.01, max: 1e6 } };
const LIGHT_TYPES = {
  spot: { views: 1, fields: { position: { kind: "vec3", unit: "m" }, target: { kind: "vec3", unit: "m" }, intensity,
    cutoff_deg: { kind: "float", unit: "°", lo: 1, hi: 89, slider: { scale: "linear", min: 5, max: 89, step: 1 } },
    beam_deg: { kind: "float", unit: "°", lo: 0, hi: 89, slider: { scale: "linear", min: 0, max: 89, step: 1 } } } },
  point: { views: 6, fields: { position: { kind: "vec3", unit: "m" }, intensity } },
  directional: { views: 1, fields: { direction: { kind: "vec3" },
    irradiance: { ...intensity, doc: "irradiance", unit: "W/m²" } } },
};

export function withCatalogue(hello) {
  if (!hello.methods) {
    hello.methods = Object.entries(hello.method_views).map(([name, views]) => ({
      name, description: DESCRIPTIONS[name], kind: name === "reference" ? "path_traced" : "raster", views }));
  }
  hello.legends ||= LEGENDS;
  hello.light_types ||= LIGHT_TYPES;
  return hello;
}
