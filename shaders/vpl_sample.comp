// VPLs from the RSM. The RSM's texels, in Morton (Z-curve) order, are cut into vpl_count runs of
// equal length: compact strata that partition the RSM exactly. VPL i carries the total flux of its
// stratum, so the VPL flux sums to the RSM flux exactly. It sits on one texel of its stratum, chosen
// by a fixed per-VPL random number u (a static pattern: stable while the light moves; accumulated
// samples rotate it, see uRotation):
//   VPL_IMPORTANCE 0: the first lit texel at or after offset u * run length (cyclically);
//   VPL_IMPORTANCE 1: the texel where the run's cumulative flux luminance passes u * total.
// One work group of 64 threads per VPL, each thread a contiguous chunk of the run. (Loops stay far
// below llvmpipe's cap of 65535 iterations per loop.)
#include "common.glsl"
#include "morton.glsl"

#ifndef THREADS
#define THREADS 64
#endif
layout(local_size_x = THREADS) in;

layout(std430, binding = 0) writeonly buffer VplLights { Vpl vplLights[]; };

uniform sampler2D rsmPosition;
uniform sampler2D rsmNormal;
uniform sampler2D rsmFlux;
uniform int uRsmSize;
uniform int uRsmTilesPerRow;
uniform int uRsmViews;  // tiles in the atlas
uniform int uVplCount;  // VPLs per generation (renderer: vpl_count)
uniform uint uSeed;
uniform float uRotation;  // accumulation: sample s shifts every u by s * golden ratio (mod 1), so the
                          // union of the samples' VPLs stays stratified inside every stratum

shared vec4 chunkSums[THREADS];  // rgb flux, a luminance
shared uint firstLitOffset;


vec3 fluxAt(uint m) { return texelFetch(rsmFlux, rsmAtlasTexel(m, uRsmSize, uRsmTilesPerRow), 0).rgb; }

void main() {
    uint vpl = gl_WorkGroupID.x;
    uint thread = gl_LocalInvocationID.x;
    uint texels = uint(uRsmViews * uRsmSize * uRsmSize);
    uint quotient = texels / uint(uVplCount);
    uint remainder = texels % uint(uVplCount);
    uint start = vpl * quotient + min(vpl, remainder);
    uint count = quotient + (vpl < remainder ? 1u : 0u);
    uint chunk = (count + THREADS - 1u) / THREADS;
    uint chunkStart = min(thread * chunk, count);
    uint chunkEnd = min(chunkStart + chunk, count);
    float u = fract(hashFloat(vpl ^ hashUint(uSeed)) + uRotation);
    uint first = min(uint(u * float(count)), count - 1u);

    if (thread == 0u) firstLitOffset = 0xffffffffu;
    barrier();
    vec4 sum = vec4(0.0);
    uint nearest = 0xffffffffu;  // smallest (k - first) mod count over lit texels of this chunk
    for (uint k = chunkStart; k < chunkEnd; ++k) {
        vec3 flux = fluxAt(start + k);
        sum += vec4(flux, luminance(flux));
        if (flux.r + flux.g + flux.b > 0.0) nearest = min(nearest, (k + count - first) % count);
    }
    chunkSums[thread] = sum;
    atomicMin(firstLitOffset, nearest);
    barrier();
    if (thread != 0u) return;

    vec4 total = vec4(0.0);
    for (int t = 0; t < THREADS; ++t) total += chunkSums[t];
    int chosen = -1;
#if VPL_IMPORTANCE
    if (total.a > 0.0) {
        float target = u * total.a;
        float running = 0.0;
        uint t = 0u;
        while (t < THREADS - 1u && running + chunkSums[t].a < target) running += chunkSums[t++].a;
        uint k = min(t * chunk, count - 1u);
        uint end = min(k + chunk, count);
        for (; k < end; ++k) {
            running += luminance(fluxAt(start + k));
            chosen = int(k);
            if (running >= target) break;
        }
        // Land on a lit texel even if rounding ran past the last one.
        if (luminance(fluxAt(start + uint(chosen))) <= 0.0 && firstLitOffset != 0xffffffffu)
            chosen = int((first + firstLitOffset) % count);
    }
#else
    if (firstLitOffset != 0xffffffffu) chosen = int((first + firstLitOffset) % count);
#endif
    Vpl light;
    light.position = vec4(0.0);
    light.normal = vec4(0.0, 0.0, 1.0, 0.0);
    light.flux = vec4(0.0);
    if (chosen >= 0) {
        ivec2 texel = rsmAtlasTexel(start + uint(chosen), uRsmSize, uRsmTilesPerRow);
        light.position = vec4(texelFetch(rsmPosition, texel, 0).xyz, 1.0);
        light.normal = vec4(normalize(texelFetch(rsmNormal, texel, 0).xyz), 0.0);
        light.flux = vec4(total.rgb, 0.0);
    }
    vplLights[vpl] = light;
}
