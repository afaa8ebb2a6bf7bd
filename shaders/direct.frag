// The direct view's pass: L0 = rho / pi * E0 (direct.glsl) at every pixel. The final and indirect views
// do not run it: the composition shades direct light itself.
#include "direct.glsl"

uniform sampler2D gbufferPosition;
uniform sampler2D gbufferNormal;
uniform sampler2D gbufferAlbedo;

out vec4 outRadiance;

void main() {
    ivec2 pixel = ivec2(gl_FragCoord.xy);
    vec4 position = texelFetch(gbufferPosition, pixel, 0);
    if (position.w == 0.0) {
        outRadiance = vec4(0.0);
        return;
    }
    vec3 n = texelFetch(gbufferNormal, pixel, 0).xyz;
    vec3 albedo = texelFetch(gbufferAlbedo, pixel, 0).rgb;
    outRadiance = vec4(albedo * INV_PI * directIrradiance(position.xyz, n), 1.0);
}
