// Direct light of the spot, deferred: E0 = I f(theta) V max(0, n.w) / r^2, L0 = rho / pi * E0.
#include "common.glsl"
#include "spot.glsl"

uniform sampler2D gbufferPosition;
uniform sampler2D gbufferNormal;
uniform sampler2D gbufferAlbedo;
uniform sampler2DShadow shadowDepth;  // compare mode on: returns the lit fraction of a 2x2 footprint
uniform mat4 uLightViewProjection;
uniform float uShadowTexelAngle;      // 2 tan(fov/2) / size: a texel's width at unit distance

out vec4 outRadiance;

// PCF over a 3x3-texel footprint from four hardware 2x2 comparisons. The lookup point moves one texel footprint along the normal, and toward the light (a pure
// depth bias: it stays on the same shadow-map ray) by what a surface tilted by the incidence angle
// gains in depth across the PCF radius. That removes acne at grazing angles without the
// light leaking of a large constant bias.
float shadowVisibility(vec3 x, vec3 n, vec3 w, float cosSurface, float distanceToLight) {
    float texelWorld = uShadowTexelAngle * distanceToLight;
    float tanIncidence = min(sqrt(max(1.0 - cosSurface * cosSurface, 0.0)) / cosSurface, 10.0);
    vec3 offsetPosition = x + n * texelWorld + w * ((1.5 * tanIncidence + 0.5) * texelWorld);
    vec4 clip = uLightViewProjection * vec4(offsetPosition, 1.0);
    if (clip.w <= 0.0) return 0.0;
    // The cone lies inside the frustum; clamping keeps PCF taps at its border on the map.
    vec3 coord = clamp(clip.xyz / clip.w * 0.5 + 0.5, 0.0, 1.0);
    vec2 texel = 1.0 / vec2(textureSize(shadowDepth, 0));
    float lit = 0.0;
    for (int i = 0; i < 4; ++i) {
        vec2 offset = (vec2(i & 1, i >> 1) - 0.5) * texel;
        lit += texture(shadowDepth, vec3(coord.xy + offset, coord.z));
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
    vec3 toLight = uLightPosition - x;
    float r2 = dot(toLight, toLight);
    vec3 w = toLight * inversesqrt(r2);
    float cosSurface = dot(n, w);
    float falloff = spotFalloffToward(x);
    vec3 radiance = vec3(0.0);
    if (cosSurface > 0.0 && falloff > 0.0) {
        float visibility = shadowVisibility(x, n, w, cosSurface, sqrt(r2));
        radiance = albedo * INV_PI * uLightIntensity * (falloff * visibility * cosSurface / r2);
    }
    outRadiance = vec4(radiance, 1.0);
}
