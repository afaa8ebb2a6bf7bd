// The near field's bins (see gather.glsl): each VPL, one invocation, adds its index to every tile of
// NEAR_TILE x NEAR_TILE gathered pixels whose world-space box (near_bounds.comp) its sphere of radius
// R_i meets and that has a point in front of the VPL (a VPL lights nothing behind it: the floor's
// VPLs skip the floor's tiles). The candidates are the tiles of a square around the sphere's
// projection, or every tile when the sphere reaches the camera's near side. near_field.frag then
// walks each pixel's tile list. A tile with more than NEAR_TILE_CAPACITY VPLs keeps its count and is
// gathered without a near field.
#include "common.glsl"
#include "near.glsl"

layout(local_size_x = 64) in;

layout(std430, binding = 0) readonly buffer VplLights { Vpl vplLights[]; };
layout(std430, binding = 2) readonly buffer NearBounds { vec4 nearBounds[]; };  // per tile: min, max

uniform int uTotalVpls;
uniform mat4 uViewProjection;
uniform vec2 uScreenSize;     // full resolution
uniform int uScale;           // a bin holds the full-resolution pixels p with p / s in its gathered pixels

const float MARGIN = 1.5;  // a sphere off the view's axis projects longer than radius / depth

void main() {
    int vpl = int(gl_GlobalInvocationID.x);
    if (vpl >= uTotalVpls || uNearPixels <= 0.0) return;
    Vpl light = vplLights[vpl];
    if (light.position.w == 0.0) return;
    float radius = nearRadius(light.position.xyz);
    vec4 clip = uViewProjection * vec4(light.position.xyz, 1.0);
    ivec2 first = ivec2(0), last = uTiles - 1;
    if (clip.w > 2.0 * radius) {
        vec2 centre = (clip.xy / clip.w * 0.5 + 0.5) * uScreenSize / float(uScale);
        float halfSize = MARGIN * radius / (clip.w * uPixelAngle) / float(uScale) + 1.0;
        first = max(ivec2(floor((centre - halfSize) / float(NEAR_TILE))), ivec2(0));
        last = min(ivec2(floor((centre + halfSize) / float(NEAR_TILE))), uTiles - 1);
    }
    for (int y = first.y; y <= last.y; ++y) {
        for (int x = first.x; x <= last.x; ++x) {
            int tile = y * uTiles.x + x;
            vec3 lowCorner = nearBounds[2 * tile].xyz, highCorner = nearBounds[2 * tile + 1].xyz;
            if (any(greaterThan(lowCorner, highCorner))) continue;  // no geometry
            vec3 nearest = clamp(light.position.xyz, lowCorner, highCorner);
            vec3 d = nearest - light.position.xyz;
            if (dot(d, d) >= radius * radius) continue;
            vec3 support = mix(lowCorner, highCorner, greaterThan(light.normal.xyz, vec3(0.0)));
            if (dot(light.normal.xyz, support - light.position.xyz) <= 0.0) continue;
            uint slot = atomicAdd(nearBins[tile], 1u);
            if (slot < uint(NEAR_TILE_CAPACITY)) nearBins[nearList(tile) + int(slot)] = uint(vpl);
        }
    }
}
