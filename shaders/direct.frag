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

// 3x3 PCF; the lookup point moves along the normal by about one texel's footprint, which removes
// acne on lit surfaces without the light leaking of a large constant bias.
float shadowVisibility(vec3 x, vec3 n, float distanceToLight) {
    vec3 offsetPosition = x + n * (1.5 * uShadowTexelAngle * distanceToLight);
    vec4 clip = uLightViewProjection * vec4(offsetPosition, 1.0);
    vec3 ndc = clip.xyz / clip.w;
    vec3 coord = ndc * 0.5 + 0.5;
    if (clip.w <= 0.0 || any(lessThan(coord.xy, vec2(0.0))) || any(greaterThan(coord.xy, vec2(1.0)))) {
        return 0.0;  // outside the light's frustum is outside its cone
    }
    vec2 texel = 1.0 / vec2(textureSize(shadowDepth, 0));
    float lit = 0.0;
    for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
            lit += texture(shadowDepth, vec3(coord.xy + vec2(dx, dy) * texel, coord.z));
        }
    }
    return lit / 9.0;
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
        float visibility = shadowVisibility(x, n, sqrt(r2));
        radiance = albedo * INV_PI * uLightIntensity * (falloff * visibility * cosSurface / r2);
    }
    outRadiance = vec4(radiance, 1.0);
}
