// Geometry-aware blur that undoes interleaved sampling, separable: a horizontal pass over the
// deinterleaved gather (BLUR_VERTICAL 0), then a vertical pass (BLUR_VERTICAL 1). Each takes k + 1
// taps centred on the pixel, the two ends (one residue mod k, so one VPL group) at half weight: the
// window holds every residue once in its direction, so the two passes cover all k x k VPL groups, and
// it has no half-pixel shift (an even k-tap box moves the image by half a pixel: a 2% bias on a
// foreshortened wall, where indirect light changes 3% from one pixel to the next). Neighbours across
// a depth or normal discontinuity are left out so indirect light keeps its edges; an end whose twin
// is left out takes the group's whole weight. From the fourth accumulated sample on (uSymmetric) a
// neighbour whose mirror twin is across a crease is left out too, so there the window does not lean to
// one side (renderer/passes/blur.py: symmetric_window). The VPLs' near parts are not blurred: they are
// drawn at full resolution (near_field.frag) and added after the upsampling (compose.glsl), or at
// k > 4 at the gathered pixels, and then the vertical pass adds them (uNearFull 0).
// Works at the indirect resolution: pixel p stands for full-resolution pixel p * s + uGatherOffset.
uniform sampler2D blurSource;     // pass 1: deinterleaved (see indirect.frag); pass 2: plain
uniform sampler2D indirectNear;   // the near parts at the gathered pixels when uNearFull is 0
uniform int uNearFull;            // renderer/passes/near_field.py: near_full_resolution
uniform sampler2D gbufferNormal;  // full resolution; w: distance to the eye
uniform int uInterleave;          // k, a power of two
uniform int uInterleaveShift;     // log2 k
uniform ivec2 uSubSize;
uniform int uScale;               // indirect_scale s
uniform ivec2 uGatherOffset;      // the full-resolution pixel of each s x s block the gather shaded
uniform ivec2 uSize;              // indirect resolution
uniform float uDepthTolerance;    // relative depth difference accepted
uniform float uNormalTolerance;   // minimum n . n0 accepted
uniform int uSymmetric;           // 1: centred at creases (renderer/passes/blur.py: symmetric_window)

out vec4 outIrradiance;

vec4 source(ivec2 p) {
#if BLUR_VERTICAL
    return texelFetch(blurSource, p, 0);
#else
    // Shifts and masks: llvmpipe has no vector integer division.
    return texelFetch(blurSource, (p & (uInterleave - 1)) * uSubSize + (p >> uInterleaveShift), 0);
#endif
}

vec4 normalDepthAt(ivec2 p) {
    ivec2 full = min(p * uScale + uGatherOffset, textureSize(gbufferNormal, 0) - 1);
    return texelFetch(gbufferNormal, full, 0);
}

bool insideImage(ivec2 q) {
    return all(greaterThanEqual(q, ivec2(0))) && all(lessThan(q, uSize));
}

bool depthGoesOn(vec4 normalDepth, vec4 normalDepth0) {
    return abs(normalDepth.w - normalDepth0.w) <= uDepthTolerance * normalDepth0.w;
}

// Whether neighbour q lies across a crease from the pixel: its depth goes on but its normal turns by
// more than a curved surface does between neighbours.
const float CREASE_COSINE = 0.5;

bool acrossCrease(ivec2 q, vec4 normalDepth0) {
    if (!insideImage(q)) return false;
    vec4 normalDepth = normalDepthAt(q);
    return depthGoesOn(normalDepth, normalDepth0) && dot(normalDepth.xyz, normalDepth0.xyz) < CREASE_COSINE;
}

void main() {
    ivec2 pixel = ivec2(gl_FragCoord.xy);
    vec4 centre = source(pixel);
    int k = uInterleave;
    if (k == 1 || centre.a == 0.0) {
        outIrradiance = centre;
        return;
    }
#if BLUR_VERTICAL
    ivec2 direction = ivec2(0, 1);
#else
    ivec2 direction = ivec2(1, 0);
#endif
    vec4 normalDepth0 = normalDepthAt(pixel);
    int halfWidth = k / 2;
    int creases = 0;  // bit i + halfWidth: tap i is across a crease
    if (uSymmetric != 0) {
        for (int i = -halfWidth; i <= halfWidth; ++i) {
            if (acrossCrease(pixel + direction * i, normalDepth0)) creases |= 1 << (i + halfWidth);
        }
    }
    vec3 sum = vec3(0.0);
    float weight = 0.0;
    vec3 endSum = vec3(0.0);
    int ends = 0;
    for (int i = -halfWidth; i <= halfWidth; ++i) {
        // Beside a crease, a neighbour whose mirror twin is across it would pull the window off the pixel.
        if ((creases & (1 << (halfWidth - i))) != 0) continue;
        ivec2 q = pixel + direction * i;
        if (!insideImage(q)) continue;
        vec4 sampleValue = source(q);
        if (sampleValue.a == 0.0) continue;
        vec4 normalDepth = normalDepthAt(q);
        if (!depthGoesOn(normalDepth, normalDepth0) || dot(normalDepth.xyz, normalDepth0.xyz) < uNormalTolerance) {
            continue;
        }
        if (abs(i) == halfWidth) {
            endSum += sampleValue.rgb;
            ends += 1;
        } else {
            sum += sampleValue.rgb;
            weight += 1.0;
        }
    }
    if (ends > 0) {
        sum += endSum / float(ends);
        weight += 1.0;
    }
    vec3 blurred = weight > 0.0 ? sum / weight : centre.rgb;
#if BLUR_VERTICAL
    if (uNearFull == 0) blurred += texelFetch(indirectNear, pixel, 0).rgb;
#endif
    outIrradiance = vec4(blurred, 1.0);
}
