// Geometry-aware k x k blur that undoes interleaved sampling: the window holds each VPL group once;
// neighbours across a depth or normal discontinuity are left out so indirect light keeps its edges.
uniform sampler2D indirectInterleaved;  // deinterleaved: see indirect.frag
uniform sampler2D gbufferNormal;        // w: distance to the eye
uniform int uInterleave;  // k, a power of two
uniform int uInterleaveShift;  // log2 k
uniform ivec2 uSubSize;
uniform float uDepthTolerance;   // relative depth difference accepted
uniform float uNormalTolerance;  // minimum n . n0 accepted

out vec4 outIrradiance;

vec4 gathered(ivec2 pixel) {
    // Shifts and masks: llvmpipe has no vector integer division.
    return texelFetch(indirectInterleaved, (pixel & (uInterleave - 1)) * uSubSize + (pixel >> uInterleaveShift), 0);
}

void main() {
    ivec2 pixel = ivec2(gl_FragCoord.xy);
    vec4 centre = gathered(pixel);
    int k = uInterleave;
    if (k == 1 || centre.a == 0.0) {
        outIrradiance = centre;
        return;
    }
    ivec2 size = textureSize(gbufferNormal, 0);
    vec4 normalDepth0 = texelFetch(gbufferNormal, pixel, 0);
    vec3 n0 = normalDepth0.xyz;
    float z0 = normalDepth0.w;
    vec3 sum = vec3(0.0);
    float weight = 0.0;
    int first = -(k / 2);
    for (int dy = first; dy < first + k; ++dy) {
        for (int dx = first; dx < first + k; ++dx) {
            ivec2 q = pixel + ivec2(dx, dy);
            if (any(lessThan(q, ivec2(0))) || any(greaterThanEqual(q, size))) continue;
            vec4 sampleValue = gathered(q);
            if (sampleValue.a == 0.0) continue;
            vec4 normalDepth = texelFetch(gbufferNormal, q, 0);
            if (abs(normalDepth.w - z0) > uDepthTolerance * z0 || dot(normalDepth.xyz, n0) < uNormalTolerance) continue;
            sum += sampleValue.rgb;
            weight += 1.0;
        }
    }
    outIrradiance = vec4(weight > 0.0 ? sum / weight : centre.rgb, 1.0);
}
