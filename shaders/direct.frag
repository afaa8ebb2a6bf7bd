// Direct light of every light, deferred: E0 = sum over lights of I f(theta) V max(0, n.w) / r^2 (spot,
// point; f = 1 for a point light) or E V max(0, n.w) (directional); L0 = rho / pi * E0.
#include "common.glsl"
#include "lights.glsl"

uniform sampler2D gbufferPosition;
uniform sampler2D gbufferNormal;
uniform sampler2D gbufferAlbedo;
uniform sampler2DShadow shadowDepth;  // the atlas of every light's views; compare mode on
uniform mat4 uViewProjection[MAX_LIGHT_VIEWS];
uniform float uViewTexel[MAX_LIGHT_VIEWS];  // a texel's width: at unit distance (perspective), or metres
uniform int uViewOrthographic[MAX_LIGHT_VIEWS];
uniform int uShadowTile;         // texels per tile side
uniform int uShadowTilesPerRow;

out vec4 outRadiance;

// PCF over a 3x3-texel footprint from four hardware 2x2 comparisons. The lookup point moves one texel
// footprint along the normal, and toward the light (a pure depth bias: it stays on the same
// shadow-map ray) by what a surface tilted by the incidence angle gains in depth across the PCF
// radius. That removes acne at grazing angles without the light leaking of a large constant bias.
float shadowVisibility(int light, vec3 x, vec3 n, vec3 w, float cosSurface, float r2) {
    int view = lightViewOf(light, x);
    float texelWorld = uViewTexel[view] * (uViewOrthographic[view] != 0 ? 1.0 : sqrt(r2));
    float tanIncidence = min(sqrt(max(1.0 - cosSurface * cosSurface, 0.0)) / cosSurface, 10.0);
    vec3 offsetPosition = x + n * texelWorld + w * ((1.5 * tanIncidence + 0.5) * texelWorld);
    view = lightViewOf(light, offsetPosition);  // the offset may cross into a neighbouring cube face
    vec4 clip = uViewProjection[view] * vec4(offsetPosition, 1.0);
    if (clip.w <= 0.0) return 0.0;
    // Taps stay inside the view's own tile (the cone, cube face or scene box lies inside it).
    vec3 ndc = clip.xyz / clip.w * 0.5 + 0.5;
    float tile = float(uShadowTile);
    vec2 inTile = clamp(ndc.xy * tile, 1.0, tile - 1.0);
    vec2 origin = vec2(atlasTileOrigin(view, uShadowTilesPerRow, uShadowTile));
    vec2 atlasTexel = 1.0 / vec2(textureSize(shadowDepth, 0));
    vec2 coord = (origin + inTile) * atlasTexel;
    float depth = clamp(ndc.z, 0.0, 1.0);
    float lit = 0.0;
    for (int i = 0; i < 4; ++i) {
        vec2 offset = (vec2(i & 1, i >> 1) - 0.5) * atlasTexel;
        lit += texture(shadowDepth, vec3(coord + offset, depth));
    }
    return lit * 0.25;
}

void main() {
    ivec2 pixel = ivec2(gl_FragCoord.xy);
    vec4 position = texelFetch(gbufferPosition, pixel, 0);
    if (position.w == 0.0) {
        outRadiance = vec4(0.0);
        return;
    }
    vec3 x = position.xyz;
    vec3 n = texelFetch(gbufferNormal, pixel, 0).xyz;
    vec3 albedo = texelFetch(gbufferAlbedo, pixel, 0).rgb;
    vec3 irradiance = vec3(0.0);
    for (int light = 0; light < uLightCount; ++light) {
        vec3 w;
        float r2;
        vec3 intensity = lightToward(light, x, w, r2);
        float cosSurface = dot(n, w);
        if (cosSurface <= 0.0 || max(intensity.r, max(intensity.g, intensity.b)) <= 0.0) continue;
        irradiance += intensity * (shadowVisibility(light, x, n, w, cosSurface, r2) * cosSurface / r2);
    }
    outRadiance = vec4(albedo * INV_PI * irradiance, 1.0);
}
