// The near parts of the VPLs (see gather.glsl) at every gathered pixel: the pixel walks the list of
// its screen tile (near_bins.comp), which its neighbours share, so a shader's lanes walk one list.
// A tile whose list overflowed has no near field (the gather then takes all of every VPL there).
#include "gather.glsl"

uniform sampler2D gbufferPosition;
uniform sampler2D gbufferNormal;
uniform int uScale;            // indirect_scale s: gathered pixel p is full-resolution p * s + ...
uniform ivec2 uGatherOffset;   // ... this

out vec4 outNear;

void main() {
    ivec2 low = ivec2(gl_FragCoord.xy);
    outNear = vec4(0.0);
    int tile = nearTile(low);
    uint count = nearBins[tile];
    if (count == 0u || count > uint(NEAR_TILE_CAPACITY)) return;
    ivec2 pixel = min(low * uScale + uGatherOffset, textureSize(gbufferPosition, 0) - 1);
    vec4 position = texelFetch(gbufferPosition, pixel, 0);
    if (position.w == 0.0) return;
    vec3 x = position.xyz;
    vec3 n = texelFetch(gbufferNormal, pixel, 0).xyz;
    vec3 near = vec3(0.0);
    int list = nearList(tile);
    for (uint j = 0u; j < count; ++j) {
        int i = int(nearBins[list + int(j)]);
        Vpl light = vplLights[i];
        float weight = nearWeight(distance(x, light.position.xyz), nearRadius(light.position.xyz));
        if (weight == 0.0) continue;
        float r;
        near += weight * vplIrradiance(i, light, x, n, pixel, r);
    }
    outNear = vec4(near, 0.0);
}
