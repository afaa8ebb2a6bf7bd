// The last pass: the selected slot as linear values (the .npy output) and as display sRGB.
// Radiance views get exposure and the tone map; buffer views get a fixed mapping to [0, 1].
// COMPOSE 1 (the final view): the composition itself (compose.glsl) instead of reading final.radiance,
// one full-screen pass and two float render targets fewer. The plain program gets no COMPOSE define:
// GLSL (unlike C) makes an undefined name in #if an error, so it defaults to 0 here.
#ifndef COMPOSE
#define COMPOSE 0
#endif
#if COMPOSE
#include "compose.glsl"
#else
uniform sampler2D sourceSlot;
#endif
uniform int uMode;          // renderer/layout.py: VIEW_MAPPINGS, as the MAPPING_* defines
uniform float uExposure;    // linear factor 2^EV
uniform int uToneMap;       // renderer/passes/present.py: TONE_MAP_CODES, as the TONE_MAP_* defines
uniform vec3 uBoundsMin;
uniform vec3 uBoundsSize;
uniform float uScale;       // depth / flux normalisation
uniform vec2 uShadowNearFar;  // the first light view's, metres; (0, 0) for an orthographic one
uniform vec4 uSourceRect;     // the part of sourceSlot shown, UV offset and size: all, or one ISM tile

in vec2 vUV;
layout(location = 0) out vec4 outLinear;
layout(location = 1) out vec4 outDisplay;

vec3 toneMap(vec3 c) {
    if (uToneMap == TONE_MAP_REINHARD) return c / (1.0 + c);
    if (uToneMap == TONE_MAP_ACES) return clamp(c * (2.51 * c + 0.03) / (c * (2.43 * c + 0.59) + 0.14), 0.0, 1.0);  // ACES fit (Narkowicz 2015)
    return c;
}

vec3 encodeSrgb(vec3 c) {
    c = clamp(c, 0.0, 1.0);
    return mix(12.92 * c, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(0.0031308, c));
}

// A perspective shadow map's depth is nearly 1 everywhere but next to the light: show the distance
// along the view instead, 0 at near and 1 at far (an orthographic map's depth is linear already).
float linearShadowDepth(float depth) {
    if (depth >= 1.0) return 1.0;
    float n = uShadowNearFar.x, f = uShadowNearFar.y;
    if (f <= 0.0) return depth;
    float z = 2.0 * depth - 1.0;
    float eye = 2.0 * n * f / (f + n - z * (f - n));
    return clamp((eye - n) / (f - n), 0.0, 1.0);
}

void main() {
#if COMPOSE
    vec3 direct, indirect;
    composedRadiance(ivec2(gl_FragCoord.xy), direct, indirect);
    vec4 s = vec4(direct + indirect, 1.0);
#else
    vec4 s;
    if (uSourceRect.z < 1.0 || uSourceRect.w < 1.0) {  // one tile, enlarged: its own texels, never its neighbours'
        ivec2 size = textureSize(sourceSlot, 0);
        vec2 texel = (uSourceRect.xy + vUV * uSourceRect.zw) * vec2(size);
        s = texelFetch(sourceSlot, clamp(ivec2(floor(texel)), ivec2(0), size - 1), 0);
    } else {
        s = texture(sourceSlot, vUV);
    }
#endif
    vec3 value;
    if (uMode == MAPPING_RADIANCE) value = s.rgb;
    else if (uMode == MAPPING_POSITION) value = s.a > 0.0 ? (s.rgb - uBoundsMin) / uBoundsSize : vec3(0.0);
    else if (uMode == MAPPING_NORMAL) value = dot(s.rgb, s.rgb) > 0.0 ? s.rgb * 0.5 + 0.5 : vec3(0.0);
    else if (uMode == MAPPING_ALBEDO) value = s.rgb;                             // albedo, overlay
    else if (uMode == MAPPING_DISTANCE) value = vec3(s.r > 0.0 ? 1.0 - s.r * uScale : 0.0);  // to the eye
    else if (uMode == MAPPING_SHADOW_DEPTH) value = vec3(1.0 - linearShadowDepth(s.r));
    else if (uMode == MAPPING_FLUX) value = s.rgb * uScale;                      // RSM flux
    else value = s.r < 0.0 ? vec3(0.35, 0.0, 0.0) : vec3(1.0 - s.r);            // MAPPING_ISM_DEPTH, holes red
    outLinear = vec4(value, 1.0);
    vec3 display = uMode == MAPPING_RADIANCE ? toneMap(value * uExposure) : value;
    outDisplay = vec4(encodeSrgb(display), 1.0);
}
