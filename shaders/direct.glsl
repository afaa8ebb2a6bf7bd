// Direct light of every light at a G-buffer pixel: E0 = sum over lights of I f(theta) V max(0, n.w) / r^2
// (spot, point; f = 1 for a point light) or E V max(0, n.w) (directional); L0 = rho / pi * E0. Shared
// by the direct view's pass (direct.frag) and the composition (compose.glsl), which shades direct light
// itself: one full-screen pass and one float target fewer per frame.
#ifndef DIRECT_GLSL
#define DIRECT_GLSL
#ifndef MULTI_VIEW_LIGHTS
#define MULTI_VIEW_LIGHTS 1  // the general case; renderer/passes/direct.py: direct_defines
#endif
// With one view per light the layout fixes how many lights there are (renderer/passes/direct.py), so
// the loop over them has constant bounds and unrolls, and each light's view is the light's own index:
// llvmpipe then loads their uniforms once, not lane by lane. 0: the count is uLightCount.
#ifndef LIGHT_COUNT
#define LIGHT_COUNT 0
#endif
#include "common.glsl"
#include "lights.glsl"

uniform sampler2DShadow shadowDepth;  // the atlas of every light's views; compare mode on
uniform mat4 uViewProjection[MAX_LIGHT_VIEWS];
uniform float uViewTexel[MAX_LIGHT_VIEWS];  // a texel's width: at unit distance (perspective), or metres
uniform int uViewOrthographic[MAX_LIGHT_VIEWS];
uniform int uShadowTile;         // texels per tile side
uniform int uShadowTilesPerRow;

// PCF over a 3x3-texel footprint from four hardware 2x2 comparisons, in view `view` at the (offset)
// lookup point p. Taps stay inside the view's own tile (the cone, cube face or scene box lies inside it).
float shadowLookup(int view, vec3 p) {
    vec4 clip = uViewProjection[view] * vec4(p, 1.0);
    // No early return behind the view (w <= 0): a select at the end. The return made llvmpipe run
    // the taps below under a branch, 4-5 ms of a 19 ms present pass at 512x512; the values are the same.
    vec3 ndc = clip.xyz / max(clip.w, 1e-30) * 0.5 + 0.5;
    float tile = float(uShadowTile);
    vec2 inTile = clamp(ndc.xy * tile, 1.0, tile - 1.0);
    vec2 origin = vec2(atlasTileOrigin(view, uShadowTilesPerRow, uShadowTile));
    vec2 atlasTexel = 1.0 / vec2(textureSize(shadowDepth, 0));
    vec2 coord = (origin + inTile) * atlasTexel;
    float depth = clamp(ndc.z, 0.0, 1.0);
    float lit = 0.0;
    // textureLod: the callers reach this past per-pixel branches, where implicit derivatives are
    // undefined (GLSL 4.30, 8.9); the atlas has one level, so the values are the same bit for bit.
    for (int i = 0; i < 4; ++i) {
        vec2 offset = (vec2(i & 1, i >> 1) - 0.5) * atlasTexel;
        lit += textureLod(shadowDepth, vec3(coord + offset, depth), 0.0);
    }
    return clip.w > 0.0 ? lit * 0.25 : 0.0;
}

// The lookup point moves one texel footprint along the normal, and toward the light (a pure depth
// bias: it stays on the same shadow-map ray) by what a surface tilted by the incidence angle gains in
// depth across the PCF radius. That removes acne at grazing angles without the light leaking of a
// large constant bias. The tilt counts up to tan = 2 (63 degrees): past it the normal offset, which
// lies 1 / cos(i) texels off the surface along the light, holds the acne off up to about 82 degrees
// (where a surface gets a seventh of the light), and a depth bias of up
// to 15.5 texels (at tan = 10, as it was) lit a band under every occluder within reach, the sun's light
// along the closed box's wall-ceiling seams, where the walls stand almost parallel to it (136 -> 28
// such pixels at 128x128; Sponza's sunlit direct mean 1.092 -> 1.066 of Mitsuba's, Sibenik's the same).
vec3 shadowLookupPoint(int view, vec3 x, vec3 n, vec3 w, float cosSurface, float r2) {
    float texelWorld = uViewTexel[view] * (uViewOrthographic[view] != 0 ? 1.0 : sqrt(r2));
    float tanIncidence = min(sqrt(max(1.0 - cosSurface * cosSurface, 0.0)) / cosSurface, 2.0);
    return x + n * texelWorld + w * ((1.5 * tanIncidence + 0.5) * texelWorld);
}

float shadowVisibility(int light, vec3 x, vec3 n, vec3 w, float cosSurface, float r2) {
#if MULTI_VIEW_LIGHTS
    vec3 p = shadowLookupPoint(lightViewOf(light, x), x, n, w, cosSurface, r2);
    return shadowLookup(lightViewOf(light, p), p);  // the offset may cross into a neighbouring cube face
#else
    // Every light has one view, so the view is the same at every pixel: llvmpipe then loads its
    // uniforms once, not lane by lane (about 2 of Sibenik's 13 ms of direct light at 512x512). The
    // views are laid out in light order (Frame.light_uniforms), so it is the light's index.
    int view = light;
    return shadowLookup(view, shadowLookupPoint(view, x, n, w, cosSurface, r2));
#endif
}

// E0 at world point x with unit normal n (facing the camera), W / m^2.
vec3 directIrradiance(vec3 x, vec3 n) {
    vec3 irradiance = vec3(0.0);
#if LIGHT_COUNT > 0
    for (int light = 0; light < LIGHT_COUNT; ++light) {
#else
    for (int light = 0; light < uLightCount; ++light) {
#endif
        vec3 w;
        float r2;
        vec3 intensity = lightToward(light, x, w, r2);
        float cosSurface = dot(n, w);
        if (cosSurface <= 0.0 || max(intensity.r, max(intensity.g, intensity.b)) <= 0.0) continue;
        irradiance += intensity * (shadowVisibility(light, x, n, w, cosSurface, r2) * cosSurface / r2);
    }
    return irradiance;
}
#endif
