// Composition, shared by the compose pass and the present pass of the final view (which fuses it):
// L = L0 + L1 (the first two terms of the Neumann series) with L0 = rho / pi * E0, shaded here
// (direct.glsl), and L1 = rho / pi * E1. E1 is the VPLs' far parts plus their near parts
// (near_field.frag, full resolution; at k > 4 the blur has added them at the gathered pixels,
// uNearFull 0). When the far parts were gathered at
// 1/s resolution (UPSAMPLE), they are upsampled with joint bilateral weights: the four nearest
// low-resolution samples, bilinear weights times a depth and normal similarity to this pixel, so
// indirect light does not leak across edges.
#ifndef COMPOSE_GLSL
#define COMPOSE_GLSL
#include "direct.glsl"

uniform sampler2D gbufferPosition;
uniform sampler2D indirectIrradiance;  // the far parts, at screen / s
uniform sampler2D indirectNear;        // the near parts, full resolution (when uNearFull is 1)
uniform int uNearFull;                 // 0: the near parts were drawn at the gathered pixels, the blur added them
uniform sampler2D gbufferAlbedo;
uniform sampler2D gbufferNormal;       // w: distance to the eye
uniform int uIndirectScale;            // s
uniform ivec2 uGatherOffset;           // low-resolution sample p sits at full-resolution p * s + this

vec3 upsampledIrradiance(ivec2 pixel, vec4 normalDepth) {  // normalDepth: this pixel's gbufferNormal
#if !UPSAMPLE
    return texelFetch(indirectIrradiance, pixel, 0).rgb;
#else
    ivec2 lowSize = textureSize(indirectIrradiance, 0);
    ivec2 fullSize = textureSize(gbufferNormal, 0);
    vec2 f = (vec2(pixel) - vec2(uGatherOffset)) / float(uIndirectScale);
    ivec2 base = ivec2(floor(f));
    vec2 t = f - vec2(base);
    vec3 sum = vec3(0.0);
    float weight = 0.0;
    vec3 best = vec3(0.0);
    float bestSimilarity = -1.0;
    for (int i = 0; i < 4; ++i) {
        ivec2 offset = ivec2(i & 1, i >> 1);
        ivec2 q = clamp(base + offset, ivec2(0), lowSize - 1);
        vec4 sampleNormalDepth = texelFetch(gbufferNormal, min(q * uIndirectScale + uGatherOffset, fullSize - 1), 0);
        float depthDifference = abs(sampleNormalDepth.w - normalDepth.w) / max(normalDepth.w, 1e-6);
        float similarity = max(dot(sampleNormalDepth.xyz, normalDepth.xyz), 0.0) * exp(-depthDifference * 40.0);
        vec2 bilinear = mix(1.0 - t, t, vec2(offset));
        float w = bilinear.x * bilinear.y * similarity * similarity;
        vec3 value = texelFetch(indirectIrradiance, q, 0).rgb;
        sum += w * value;
        weight += w;
        if (similarity > bestSimilarity) {
            bestSimilarity = similarity;
            best = value;
        }
    }
    return weight > 1e-4 ? sum / weight : best;
#endif
}

// Direct and one-bounce radiance of a pixel, W / (sr m^2).
void composedRadiance(ivec2 pixel, out vec3 direct, out vec3 indirect) {
    vec4 position = texelFetch(gbufferPosition, pixel, 0);
    if (position.w == 0.0) {  // no geometry: nothing lit, nothing gathered
        direct = indirect = vec3(0.0);
        return;
    }
    vec3 albedo = texelFetch(gbufferAlbedo, pixel, 0).rgb;
    vec4 normalDepth = texelFetch(gbufferNormal, pixel, 0);
    direct = albedo * INV_PI * directIrradiance(position.xyz, normalDepth.xyz);
    vec3 irradiance = upsampledIrradiance(pixel, normalDepth);
    if (uNearFull != 0) irradiance += texelFetch(indirectNear, pixel, 0).rgb;
    indirect = albedo * INV_PI * irradiance;
}
#endif
