// Composition: L = L0 + L1 with L1 = rho / pi * E1 (the first two terms of the Neumann series).
#include "common.glsl"

uniform sampler2D directRadiance;
uniform sampler2D indirectIrradiance;
uniform sampler2D gbufferAlbedo;

layout(location = 0) out vec4 outFinal;
layout(location = 1) out vec4 outIndirect;

void main() {
    ivec2 pixel = ivec2(gl_FragCoord.xy);
    vec3 direct = texelFetch(directRadiance, pixel, 0).rgb;
    vec3 irradiance = texelFetch(indirectIrradiance, pixel, 0).rgb;
    vec3 indirect = texelFetch(gbufferAlbedo, pixel, 0).rgb * INV_PI * irradiance;
    outFinal = vec4(direct + indirect, 1.0);
    outIndirect = vec4(indirect, 1.0);
}
