// VPLs from the RSM. The RSM's texels, in Morton (Z-curve) order, are cut into vpl_count runs of
// equal length: compact strata that partition the RSM exactly. VPL i carries the total flux of its
// stratum, so the VPL flux sums to the RSM flux exactly. It sits on one texel of its stratum, chosen
// by a fixed per-VPL random number (a static pattern: stable while the light moves):
//   VPL_IMPORTANCE 0: the first lit texel at or after a fixed uniform offset in the run;
//   VPL_IMPORTANCE 1: the texel where the run's cumulative flux luminance passes u * total.
#include "common.glsl"

layout(local_size_x = 64) in;

layout(std430, binding = 0) writeonly buffer VplLights { Vpl vplLights[]; };

uniform sampler2D rsmPosition;
uniform sampler2D rsmNormal;
uniform sampler2D rsmFlux;
uniform int uVplCount;
uniform int uRsmSize;
uniform uint uSeed;

uint compactBits(uint v) {
    v &= 0x55555555u;
    v = (v ^ (v >> 1)) & 0x33333333u;
    v = (v ^ (v >> 2)) & 0x0f0f0f0fu;
    v = (v ^ (v >> 4)) & 0x00ff00ffu;
    v = (v ^ (v >> 8)) & 0x0000ffffu;
    return v;
}

ivec2 mortonTexel(uint m) { return ivec2(compactBits(m), compactBits(m >> 1)); }

void main() {
    uint vpl = gl_GlobalInvocationID.x;
    if (vpl >= uint(uVplCount)) return;
    uint texels = uint(uRsmSize * uRsmSize);
    uint quotient = texels / uint(uVplCount);
    uint remainder = texels % uint(uVplCount);
    uint start = vpl * quotient + min(vpl, remainder);
    uint count = quotient + (vpl < remainder ? 1u : 0u);

    vec3 fluxSum = vec3(0.0);
    float luminanceSum = 0.0;
    for (uint k = 0u; k < count; ++k) {
        vec3 flux = texelFetch(rsmFlux, mortonTexel(start + k), 0).rgb;
        fluxSum += flux;
        luminanceSum += luminance(flux);
    }

    float u = hashFloat(vpl ^ hashUint(uSeed));
    int chosen = -1;
#if VPL_IMPORTANCE
    float target = u * luminanceSum;
    float running = 0.0;
    for (uint k = 0u; k < count && fluxSum.r + fluxSum.g + fluxSum.b > 0.0; ++k) {
        running += luminance(texelFetch(rsmFlux, mortonTexel(start + k), 0).rgb);
        chosen = int(k);
        if (running >= target) break;
    }
#else
    uint first = min(uint(u * float(count)), count - 1u);
    for (uint k = 0u; k < count; ++k) {
        uint candidate = (first + k) % count;
        vec3 flux = texelFetch(rsmFlux, mortonTexel(start + candidate), 0).rgb;
        if (flux.r + flux.g + flux.b > 0.0) {
            chosen = int(candidate);
            break;
        }
    }
#endif
    Vpl light;
    light.position = vec4(0.0);
    light.normal = vec4(0.0, 0.0, 1.0, 0.0);
    light.flux = vec4(0.0);
    if (chosen >= 0) {
        ivec2 texel = mortonTexel(start + uint(chosen));
        light.position = vec4(texelFetch(rsmPosition, texel, 0).xyz, 1.0);
        light.normal = vec4(normalize(texelFetch(rsmNormal, texel, 0).xyz), 0.0);
        light.flux = vec4(fluxSum, 0.0);
    }
    vplLights[vpl] = light;
}
