// The near parts of the VPLs (see gather.glsl) at every full-resolution pixel: they change fastest
// (the bright spots along a crease), so they are neither interleaved nor upsampled. At k > 4, where
// R_i is wide and that costs too much, at the gathered pixels (renderer/passes/near_field.py). Drawn
// as one square per bin that lists VPLs (near_tiles.vert); each pixel walks its bin's list
// (near_bins.comp), which its neighbours share, so a shader's lanes walk one list. A bin whose list
// overflowed is not drawn: it has no near field (the gather then takes all of every VPL there).
#include "gather.glsl"

uniform sampler2D gbufferPosition;
uniform sampler2D gbufferNormal;
uniform int uNearFull;         // 0: drawn at the gathered pixels, p * s + uGatherOffset
uniform int uScale;
uniform ivec2 uGatherOffset;

flat in int vTile;

out vec4 outNear;

void main() {
    ivec2 pixel = ivec2(gl_FragCoord.xy);
    if (uNearFull == 0) pixel = min(pixel * uScale + uGatherOffset, textureSize(gbufferPosition, 0) - 1);
    outNear = vec4(0.0);
    int tile = vTile;
    uint count = nearBins[tile];
    vec4 position = texelFetch(gbufferPosition, pixel, 0);
    if (position.w == 0.0) return;
    vec3 x = position.xyz;
    vec3 n = texelFetch(gbufferNormal, pixel, 0).xyz;
    vec3 near = vec3(0.0);
    int list = nearList(tile);
    for (uint j = 0u; j < count; ++j) {
        int i = int(nearBins[list + int(j)]);
        Vpl light = vplFromTexels(vplTexels, i);
        float weight = nearWeight(distance(x, light.position.xyz), nearRadius(light.position.xyz));
        if (weight == 0.0) continue;
        float r;
        near += weight * vplIrradiance(i, light, x, n, pixel, r);
    }
    outNear = vec4(near, 0.0);
}
