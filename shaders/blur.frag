// Geometry-aware k x k blur that undoes interleaved sampling: the window holds each VPL group once;
// neighbours across a depth or normal discontinuity are left out so indirect light keeps its edges.
uniform sampler2D indirectInterleaved;
uniform sampler2D gbufferNormal;
uniform sampler2D gbufferDepth;
uniform int uInterleave;
uniform float uDepthTolerance;   // relative depth difference accepted
uniform float uNormalTolerance;  // minimum n . n0 accepted

out vec4 outIrradiance;

void main() {
    ivec2 pixel = ivec2(gl_FragCoord.xy);
    vec4 centre = texelFetch(indirectInterleaved, pixel, 0);
    int k = uInterleave;
    if (k == 1 || centre.a == 0.0) {
        outIrradiance = centre;
        return;
    }
    ivec2 size = textureSize(indirectInterleaved, 0);
    vec3 n0 = texelFetch(gbufferNormal, pixel, 0).xyz;
    float z0 = texelFetch(gbufferDepth, pixel, 0).r;
    vec3 sum = vec3(0.0);
    float weight = 0.0;
    int first = -(k / 2);
    for (int dy = first; dy < first + k; ++dy) {
        for (int dx = first; dx < first + k; ++dx) {
            ivec2 q = pixel + ivec2(dx, dy);
            if (any(lessThan(q, ivec2(0))) || any(greaterThanEqual(q, size))) continue;
            vec4 sampleValue = texelFetch(indirectInterleaved, q, 0);
            if (sampleValue.a == 0.0) continue;
            float z = texelFetch(gbufferDepth, q, 0).r;
            vec3 n = texelFetch(gbufferNormal, q, 0).xyz;
            if (abs(z - z0) > uDepthTolerance * z0 || dot(n, n0) < uNormalTolerance) continue;
            sum += sampleValue.rgb;
            weight += 1.0;
        }
    }
    outIrradiance = vec4(weight > 0.0 ? sum / weight : centre.rgb, 1.0);
}
