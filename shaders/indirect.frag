// One-bounce indirect light, deferred, with ISM visibility. For VPL i:
//   E_i = Phi_i / pi * max(0, n_i . w) * max(0, n . -w) / max(r^2, r_min^2),  w = (x - x_i) / r.
// Interleaved sampling: pixel (x, y) sums only the VPLs of group (x mod k) + k (y mod k), scaled by
// vpl_count / group size; the blur pass then averages each k x k window, which holds every group once.
// The output is deinterleaved (Segovia et al. 2006): group (gx, gy) owns the sub-image at
// (gx, gy) * subSize, drawn in its own draw call with the group as a uniform, so every shader lane
// walks the same VPLs (coherent loads) and pixel (x, y) lands at (x mod k, y mod k) * subSize + (x, y) / k.
// Each VPL in the group brings its far part only, (1 - nearWeight) E_i (see gather.glsl); the near
// parts are near_field.frag's, added after the blur.
#include "gather.glsl"

uniform sampler2D gbufferPosition;
uniform sampler2D gbufferNormal;
uniform int uTotalVpls;  // VPLs of every generation (renderer: layout.total_vpls)
uniform int uInterleave;
uniform ivec2 uGroup;    // (gx, gy) of this draw
uniform ivec2 uSubSize;  // ceil(indirect resolution / k)
uniform int uScale;      // indirect_scale s: the gather runs at screen / s ...
uniform ivec2 uSize;     // ... and its pixel p shades full-resolution pixel p * s + uGatherOffset
uniform ivec2 uGatherOffset;  // in [0, s)^2, moving with the accumulated sample (renderer/core/sampling.py)
uniform int uGroupRotation;  // sample s: s mod k^2 (0 for a single frame)

out vec4 outIrradiance;

void main() {
    int k = uInterleave;
    ivec2 lowPixel = (ivec2(gl_FragCoord.xy) - uGroup * uSubSize) * k + uGroup;
    if (any(greaterThanEqual(lowPixel, uSize))) {
        outIrradiance = vec4(0.0);
        return;
    }
    ivec2 pixel = min(lowPixel * uScale + uGatherOffset, textureSize(gbufferPosition, 0) - 1);
    vec4 position = texelFetch(gbufferPosition, pixel, 0);
    if (position.w == 0.0) {
        outIrradiance = vec4(0.0);
        return;
    }
    vec3 x = position.xyz;
    vec3 n = texelFetch(gbufferNormal, pixel, 0).xyz;
    int stride = k * k;
    // Accumulated samples rotate which VPL subset a pixel group gathers, so over k^2 samples every pixel
    // sees every subset and the interleaving's fixed k x k pattern averages away.
    int group = (uGroup.x + k * uGroup.y + uGroupRotation) % stride;
    int groupSize = (uTotalVpls - group + stride - 1) / stride;

    // A tile that lists more VPLs than it holds has no near field: its pixels gather all of every VPL.
    uint nearCount = uNearPixels > 0.0 ? nearBins[nearTile(lowPixel)] : 0u;
    bool split = nearCount <= uint(NEAR_TILE_CAPACITY);
    vec3 irradiance = vec3(0.0);
    for (int i = group; i < uTotalVpls; i += stride) {
        Vpl light = vplFromTexels(vplTexels, i);
        float r;
        vec3 e = vplIrradiance(i, light, x, n, pixel, r);
        irradiance += split ? e * (1.0 - nearWeight(r, nearRadius(light.position.xyz))) : e;
    }
    outIrradiance = vec4(irradiance * (float(uTotalVpls) / float(max(groupSize, 1))), 1.0);
}
