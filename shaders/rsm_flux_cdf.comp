// Running sums of the RSM's flux along the Morton curve: cdf[m] = sum over texels 0..m of
// (rgb flux, luminance of the flux), the inverse-CDF table of equal-flux VPL strata (vpl_equal_flux.comp).
// One work group: the curve is cut into CHUNKS contiguous chunks, each invocation sums CHUNKS / THREADS
// of them, invocation 0 scans the chunk sums, then each invocation writes its chunks' running sums plus
// each chunk's offset (equal runs of zero flux stay equal across chunk boundaries). The chunks, not the invocations, fix the order of the additions: the group size
// can change without changing a bit of the table. 512 invocations: half of what GL guarantees (1024,
// also NVIDIA's limit), so the group launches whatever registers the compiler gives it.
#include "common.glsl"
#include "morton.glsl"

#define CHUNKS 1024
#define THREADS 512
#define CHUNKS_PER_THREAD (CHUNKS / THREADS)
layout(local_size_x = THREADS) in;

layout(std430, binding = 1) writeonly buffer FluxCdf { vec4 cdf[]; };

uniform sampler2D rsmFlux;
uniform int uRsmSize;
uniform int uRsmTilesPerRow;
uniform int uRsmViews;  // tiles in the atlas

shared vec4 chunkOffsets[CHUNKS];

vec4 fluxAndLuminance(uint m) {
    vec3 flux = texelFetch(rsmFlux, rsmAtlasTexel(m, uRsmSize, uRsmTilesPerRow), 0).rgb;
    precise vec4 value = vec4(flux, luminance(flux));
    return value;
}

void main() {
    uint thread = gl_LocalInvocationID.x;
    uint texels = uint(uRsmViews * uRsmSize * uRsmSize);
    uint chunk = (texels + CHUNKS - 1u) / CHUNKS;

    for (uint k = 0u; k < CHUNKS_PER_THREAD; ++k) {
        uint c = thread + k * THREADS;
        uint first = min(c * chunk, texels);
        uint end = min(first + chunk, texels);
        precise vec4 sum = vec4(0.0);
        for (uint m = first; m < end; ++m) sum += fluxAndLuminance(m);
        chunkOffsets[c] = sum;
    }
    barrier();
    if (thread == 0u) {  // exclusive scan of the chunk sums, 1024 adds
        precise vec4 running = vec4(0.0);
        for (uint t = 0u; t < CHUNKS; ++t) {
            vec4 chunkSum = chunkOffsets[t];
            chunkOffsets[t] = running;
            running += chunkSum;
        }
    }
    barrier();
    for (uint k = 0u; k < CHUNKS_PER_THREAD; ++k) {
        uint c = thread + k * THREADS;
        uint first = min(c * chunk, texels);
        uint end = min(first + chunk, texels);
        // offset + (the chunk's own running sum from 0), not offset + a + b + ...: the chunk's last
        // entry is then exactly the next chunk's offset, so a texel without flux never reads as lit
        // (the equal-flux search would put a VPL on it: no geometry, a NaN normal). That needs this
        // loop's sums bit-equal to the first loop's: `precise` keeps a compiler from evaluating the
        // two copies differently (fused or reordered; GLSL 4.30, 4.7), which llvmpipe never does.
        vec4 offset = chunkOffsets[c];
        precise vec4 running = vec4(0.0);
        for (uint m = first; m < end; ++m) {
            running += fluxAndLuminance(m);
            precise vec4 entry = offset + running;
            cdf[m] = entry;
        }
    }
}
