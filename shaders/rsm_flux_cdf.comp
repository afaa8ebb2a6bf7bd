// Running sums of the RSM's flux along the Morton curve: cdf[m] = sum over texels 0..m of
// (rgb flux, luminance of the flux), the inverse-CDF table of equal-flux VPL strata (vpl_equal_flux.comp).
// One work group: each thread sums a contiguous chunk, thread 0 scans the chunk sums, then each thread
// writes its chunk's running sums from its chunk's offset.
#include "common.glsl"
#include "morton.glsl"

#define THREADS 1024
layout(local_size_x = THREADS) in;

layout(std430, binding = 1) writeonly buffer FluxCdf { vec4 cdf[]; };

uniform sampler2D rsmFlux;
uniform int uRsmSize;
uniform int uRsmTilesPerRow;
uniform int uRsmViews;  // tiles in the atlas

shared vec4 chunkOffsets[THREADS];

vec4 fluxAndLuminance(uint m) {
    vec3 flux = texelFetch(rsmFlux, rsmAtlasTexel(m, uRsmSize, uRsmTilesPerRow), 0).rgb;
    return vec4(flux, luminance(flux));
}

void main() {
    uint thread = gl_LocalInvocationID.x;
    uint texels = uint(uRsmViews * uRsmSize * uRsmSize);
    uint chunk = (texels + THREADS - 1u) / THREADS;
    uint first = min(thread * chunk, texels);
    uint end = min(first + chunk, texels);

    vec4 sum = vec4(0.0);
    for (uint m = first; m < end; ++m) sum += fluxAndLuminance(m);
    chunkOffsets[thread] = sum;
    barrier();
    if (thread == 0u) {  // exclusive scan of the chunk sums, 1024 adds
        vec4 running = vec4(0.0);
        for (uint t = 0u; t < THREADS; ++t) {
            vec4 chunkSum = chunkOffsets[t];
            chunkOffsets[t] = running;
            running += chunkSum;
        }
    }
    barrier();
    vec4 running = chunkOffsets[thread];
    for (uint m = first; m < end; ++m) {
        running += fluxAndLuminance(m);
        cdf[m] = running;
    }
}
