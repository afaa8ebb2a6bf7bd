// Splat the point cloud into every VPL's paraboloid ISM in one dispatch: invocation (j, i) handles
// point j < points_per_ism of VPL i (a 2D grid, so no invocation divides: llvmpipe has no vector
// integer division and runs it lane by lane). Each VPL reads its own random subset of the
// cloud (a contiguous run from a hashed offset; the cloud is in random order). The depth, the
// distance over the scene diagonal, goes in with atomicMin on its float bits (ordered for
// positive floats). A splat covers (2h+1)^2 texels, h growing with the point's area over d^2.
#include "common.glsl"
#include "ism.glsl"

#ifndef MAX_SPLAT_RADIUS
#define MAX_SPLAT_RADIUS 2
#endif

layout(local_size_x = ISM_SPLAT_LOCAL_SIZE) in;

layout(std430, binding = 0) readonly buffer ScenePoints { vec4 scenePoints[]; };
layout(std430, binding = 1) readonly buffer VplLights { Vpl vplLights[]; };
layout(std430, binding = 2) buffer IsmWords { uint ismWords[]; };
#if TILE_LIST
// Only the listed VPLs' tiles (a stream's persisting VPLs keep theirs): y indexes the list.
layout(std430, binding = 3) readonly buffer TileList { uint tileList[]; };
#endif

uniform int uTotalVpls;  // VPLs of every generation (renderer: layout.total_vpls)
uniform int uPointCount;
uniform int uPointsPerIsm;
uniform int uTileSize;
uniform int uTilesPerRow;
uniform int uAtlasWidth;
uniform float uDepthScale;     // 1 / scene diagonal
uniform float uSplatRadius;    // sqrt(area per splatted point / pi), metres
uniform uint uSeed;

void main() {
    uint j = gl_GlobalInvocationID.x;
#if TILE_LIST
    uint vpl = tileList[gl_GlobalInvocationID.y];
#else
    uint vpl = gl_GlobalInvocationID.y;
#endif
    if (j >= uint(uPointsPerIsm) || vpl >= uint(uTotalVpls)) return;
    Vpl light = vplLights[vpl];
    if (light.position.w == 0.0) return;
    uint count = uint(uPointCount);
    uint offset = min(uint(hashFloat(vpl * 2654435761u ^ uSeed) * float(count)), count - 1u);
    uint pointIndex = offset + j;  // j < points_per_ism <= point count: one wrap at most
    if (pointIndex >= count) pointIndex -= count;
    vec3 q = scenePoints[pointIndex].xyz;

    vec2 uv;
    float dist, cosToNormal;
    if (!paraboloidProject(light.position.xyz, light.normal.xyz, q, uv, dist, cosToNormal)) return;
    uint depthBits = floatBitsToUint(dist * uDepthScale);
    ivec2 origin = ismTileOrigin(int(vpl), uTilesPerRow, uTileSize);
    ivec2 centre = ismTexelInTile(uv, uTileSize);

    // Footprint: angular radius r/d, and d(uv)/d(angle) = 1 / (1 + cos) on the paraboloid.
    float radiusTexels = uSplatRadius / dist * float(uTileSize) * 0.5 / (1.0 + cosToNormal);
    int h = min(int(radiusTexels), MAX_SPLAT_RADIUS);
    ivec2 lo = max(centre - h, ivec2(0));
    ivec2 hi = min(centre + h, ivec2(uTileSize - 1));
    for (int y = lo.y; y <= hi.y; ++y) {
        for (int x = lo.x; x <= hi.x; ++x) {
            ivec2 texel = origin + ivec2(x, y);
            atomicMin(ismWords[texel.y * uAtlasWidth + texel.x], depthBits);
        }
    }
}
