// One-bounce indirect light, deferred, with ISM visibility. For VPL i:
//   E_i = Phi_i / pi * max(0, n_i . w) * max(0, n . -w) / max(r^2, r_min^2),  w = (x - x_i) / r.
// Interleaved sampling: pixel (x, y) sums only the VPLs of group (x mod k) + k (y mod k), scaled by
// vpl_count / group size; the blur pass then averages each k x k window, which holds every group once.
// The output is deinterleaved (Segovia et al. 2006): group (gx, gy) owns the sub-image at
// (gx, gy) * subSize, drawn in its own draw call with the group as a uniform, so every shader lane
// walks the same VPLs (coherent loads) and pixel (x, y) lands at (x mod k, y mod k) * subSize + (x, y) / k.
#include "common.glsl"
#include "ism.glsl"

layout(std430, binding = 0) readonly buffer VplLights { Vpl vplLights[]; };

uniform sampler2D gbufferPosition;
uniform sampler2D gbufferNormal;
uniform int uTotalVpls;  // VPLs of every generation (renderer: layout.total_vpls)
uniform int uInterleave;
uniform ivec2 uGroup;    // (gx, gy) of this draw
uniform ivec2 uSubSize;  // ceil(indirect resolution / k)
uniform int uScale;      // indirect_scale s: the gather runs at screen / s ...
uniform ivec2 uSize;     // ... and its pixel p shades full-resolution pixel p * s + uGatherOffset
uniform ivec2 uGatherOffset;  // in [0, s)^2, moving with the accumulated sample (renderer/core/sampling.py)
uniform float uRMin2;  // r_min^2, m^2
uniform int uGroupRotation;  // sample s: s mod k^2 (0 for a single frame)

#if VISIBILITY
uniform sampler2D ismFilled;
uniform int uTileSize;
uniform int uTilesPerRow;
uniform float uDepthScale;  // 1 / scene diagonal
uniform float uDepthBias;   // ism_bias / scene diagonal
uniform float uJitter;      // lookup jitter, texels

// w: the unit direction from the VPL to x, r = |x - VPL|, cosLight = n_VPL . w > 0 (the loop has them).
float ismVisibility(int vpl, Vpl light, vec3 w, float r, float cosLight, float cosReceiver, ivec2 pixel) {
    vec2 uv = paraboloidUv(light.normal.xyz, w, cosLight);
    if (uJitter > 0.0) {
        uint h = hashUint(uint(pixel.x) * 73856093u ^ uint(pixel.y) * 19349663u ^ uint(vpl) * 83492791u);
        vec2 offset = vec2(hashFloat(h), hashFloat(h ^ 0x9e3779b9u)) - 0.5;
        uv += offset * (2.0 * uJitter / float(uTileSize));
    }
    return ismDepthTest(ismFilled, vpl, uv, r, cosLight, cosReceiver, uTileSize, uTilesPerRow, uDepthScale,
                        uDepthBias);
}
#endif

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

    vec3 irradiance = vec3(0.0);
    for (int i = group; i < uTotalVpls; i += stride) {
        Vpl light = vplLights[i];
        vec3 d = x - light.position.xyz;
        float r2 = dot(d, d);
        float invR = inversesqrt(max(r2, 1e-20));
        vec3 w = d * invR;
        float cosLight = dot(light.normal.xyz, w);
        float cosReceiver = -dot(n, w);
        if (light.position.w == 0.0 || cosLight <= 0.0 || cosReceiver <= 0.0) continue;
        float visibility = 1.0;
#if VISIBILITY
        visibility = ismVisibility(i, light, w, r2 * invR, cosLight, cosReceiver, pixel);
#endif
        irradiance += light.flux.rgb * (INV_PI * cosLight * cosReceiver * visibility / max(r2, uRMin2));
    }
    outIrradiance = vec4(irradiance * (float(uTotalVpls) / float(max(groupSize, 1))), 1.0);
}
