// One VPL's irradiance at a receiver, shared by the interleaved gather (indirect.frag) and the near
// field (near_field.frag). For VPL i: E_i = Phi_i / pi * max(0, n_i . w) * max(0, n . -w) / max(r^2, r_min^2),
// w = (x - x_i) / r, times its visibility (ISM or exact paraboloid map).
//
// Near-field split: close to a VPL its light changes faster than the blur's window is wide (the
// bright spots along a crease), and an interleaved gather would put it in one pixel of each window
// and spread it over the window. So each VPL's light is split by a weight nearWeight(r) that is 1
// within half a radius R_i of it and falls smoothly to 0 at R_i: the near part, w E_i, is drawn at
// every gathered pixel, from its screen tile's list of VPLs (near_bins.comp); the far part,
// (1 - w) E_i, is gathered interleaved and blurred. R_i is uNearPixels full-resolution pixels at the
// VPL's distance from the eye.
#ifndef GATHER_GLSL
#define GATHER_GLSL
#include "common.glsl"
#include "ism.glsl"
#include "near.glsl"

uniform sampler2D vplTexels;  // the VPL records, a row each (vplFromTexels)

uniform float uRMin2;        // r_min^2, m^2

#if VISIBILITY
uniform sampler2D ismFilled;
uniform int uTileSize;
uniform int uTilesPerRow;
uniform float uDepthScale;  // 1 / scene diagonal
uniform float uDepthBias;   // ism_bias / scene diagonal
uniform float uJitter;      // lookup jitter, texels

// w: the unit direction from the VPL to x, r = |x - VPL|, cosLight = n_VPL . w > 0.
float ismVisibility(int vpl, Vpl light, vec3 w, float r, float cosLight, float cosReceiver, ivec2 pixel) {
    vec2 uv = paraboloidUv(light.normal.xyz, w, cosLight);
    if (uJitter > 0.0) {
        uint h = hashUint(uint(pixel.x) * 73856093u ^ uint(pixel.y) * 19349663u ^ uint(vpl) * 83492791u);
        vec2 offset = vec2(hashFloat(h), hashFloat(h ^ 0x9e3779b9u)) - 0.5;
        uv += offset * (2.0 * uJitter / float(uTileSize));
    }
    return ismDepthTest(ismFilled, vpl, uv, r, cosLight, cosReceiver, uTileSize, uTilesPerRow, uDepthScale,
                        uDepthBias);
}
#endif

// E_i at x (normal n; `pixel` the full-resolution pixel, for the lookup jitter); `r` its distance.
vec3 vplIrradiance(int i, Vpl light, vec3 x, vec3 n, ivec2 pixel, out float r) {
    vec3 d = x - light.position.xyz;
    float r2 = dot(d, d);
    float invR = inversesqrt(max(r2, 1e-20));
    r = r2 * invR;
    vec3 w = d * invR;
    float cosLight = dot(light.normal.xyz, w);
    float cosReceiver = -dot(n, w);
    if (light.position.w == 0.0 || cosLight <= 0.0 || cosReceiver <= 0.0) return vec3(0.0);
    float visibility = 1.0;
#if VISIBILITY
    visibility = ismVisibility(i, light, w, r, cosLight, cosReceiver, pixel);
#endif
    return light.flux.rgb * (INV_PI * cosLight * cosReceiver * visibility / max(r2, uRMin2));
}
#endif
