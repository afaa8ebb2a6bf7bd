// Splat the point cloud into every VPL's paraboloid ISM in one dispatch: invocation (j, i) handles
// point j < points_per_ism of VPL i (a 2D grid, so no invocation divides: llvmpipe has no vector
// integer division and runs it lane by lane). The depth, the distance over the scene diagonal, goes
// in with atomicMin on its float bits (ordered for positive floats).
//
// Which points (view-adaptive, so a VPL beside a wall sees the wall closed): the first ones, the
// request's ism_near share, are near points, NEAR_LEVELS runs of uNearPoints from the cloud's Morton
// order centred on the VPL, level l taking every 4^l-th point (jittered) of a run 4^l times longer, so
// the density falls about as 1/d^2 and each point covers a few texels at any distance; the rest are
// far points, a random subset (a contiguous run from a hashed offset; the cloud is in random order).
// Both pick among the points that are not on one of the large triangles ism_triangles.comp draws
// exactly (ismPoints and its Morton order), so all of an ISM's points go to the small geometry. Each point stands for the area of the points it was picked among: its stride's
// cloud points near, the total over the far count far.
//
// Each point is a disk of that area facing its normal: every texel of the square around it whose ray
// meets the disk takes the disk's depth there (ray-plane, so a tilted disk is an ellipse with its own
// depths). A disk seen edge-on covers nothing beyond its centre texel: a floor point beside a floor
// VPL occludes no wall (square far splats beside oriented near ones darkened the box to 0.96x).
#include "common.glsl"
#include "ism.glsl"

#ifndef FAR_SPLAT_RADIUS
#define FAR_SPLAT_RADIUS 2
#endif
#ifndef NEAR_SPLAT_RADIUS
#define NEAR_SPLAT_RADIUS 8
#endif
#ifndef NEAR_LEVELS
#define NEAR_LEVELS 4
#endif

layout(local_size_x = ISM_SPLAT_LOCAL_SIZE) in;

layout(std430, binding = 0) readonly buffer ScenePoints { vec4 scenePoints[]; };
uniform sampler2D vplTexels;  // vpl.lights, a row per VPL (renderer/passes/ism_splat.py)
layout(std430, binding = 2) buffer IsmWords { uint ismWords[]; };
#if TILE_LIST
// Only the listed VPLs' tiles (a stream's persisting VPLs keep theirs): y indexes the list.
layout(std430, binding = 3) readonly buffer TileList { uint tileList[]; };
#endif
layout(std430, binding = 4) readonly buffer ScenePointNormals { vec4 pointNormals[]; };
layout(std430, binding = 5) readonly buffer MortonOrder { uvec2 mortonOrder[]; };  // (code, point), by code
// Each VPL's place in the Morton order, found once per VPL by the STAGE_RANK dispatch before the splat.
layout(std430, binding = 6) buffer VplRanks { uint vplRanks[]; };
// The points an ISM picks among, cloud indices in cloud (random) order: those not on a large triangle,
// which ism_triangles.comp draws exactly. mortonOrder holds the same points.
layout(std430, binding = 7) readonly buffer IsmPoints { uint ismPoints[]; };

uniform int uTotalVpls;  // VPLs of every generation (renderer: layout.total_vpls)
uniform int uPointCount;       // points an ISM picks among (ismPoints, mortonOrder)
uniform int uPointsPerIsm;
uniform int uNearPoints;       // points per near level (NEAR_LEVELS of them come first)
uniform int uTileSize;
uniform int uTilesPerRow;
uniform int uAtlasWidth;
uniform float uDepthScale;     // 1 / scene diagonal
uniform float uFarRadius;      // sqrt(area per far point / pi), metres
uniform float uNearRadius;     // sqrt(area per cloud point / pi): a stride-s level's disks are sqrt(s) times that
uniform vec3 uMortonLow;       // the Morton grid (renderer/scenes/points.py)
uniform float uMortonScale;
uniform uint uSeed;

// Bit i of the 10-bit v to bit 3i (renderer/scenes/points.py's _spread).
uint spreadBits(uint v) {
    v &= uint(MORTON_CELLS);
    v = (v | (v << 16)) & 0x030000ffu;
    v = (v | (v << 8)) & 0x0300f00fu;
    v = (v | (v << 4)) & 0x030c30c3u;
    v = (v | (v << 2)) & 0x09249249u;
    return v;
}

// The first index of the Morton order whose code is not below the one of p (a binary search).
uint mortonRank(vec3 p, uint count) {
    uvec3 cell = uvec3(clamp((p - uMortonLow) * uMortonScale, vec3(0.0), vec3(float(MORTON_CELLS))));
    uint code = spreadBits(cell.x) | (spreadBits(cell.y) << 1) | (spreadBits(cell.z) << 2);
    uint lo = 0u, hi = count;
    while (lo < hi) {
        uint mid = (lo + hi) >> 1;
        if (mortonOrder[mid].x < code) lo = mid + 1u; else hi = mid;
    }
    return lo;
}

#if STAGE_RANK
void main() {
    uint vpl = gl_GlobalInvocationID.x;
    if (vpl >= uint(uTotalVpls)) return;
    vplRanks[vpl] = mortonRank(vplFromTexels(vplTexels, int(vpl)).position.xyz, uint(uPointCount));
}
#else
uniform uint uFirstRow;  // the dispatch's first VPL row (ism_splat.py splats in batches of rows)

void main() {
    uint j = gl_GlobalInvocationID.x;
    uint row = gl_GlobalInvocationID.y + uFirstRow;
#if TILE_LIST
    uint vpl = tileList[row];
#else
    uint vpl = row;
#endif
    if (j >= uint(uPointsPerIsm) || vpl >= uint(uTotalVpls)) return;
    Vpl light = vplFromTexels(vplTexels, int(vpl));
    if (light.position.w == 0.0) return;
    uint count = uint(uPointCount);
    uint pointIndex;
    float radius;
    int maxRadius;
    if (j < uint(uNearPoints * NEAR_LEVELS)) {
        uint level = j / uint(uNearPoints);
        uint i = j - level * uint(uNearPoints);
        // 4^l, but no longer than the cloud allows (a run never wraps): a power of two either way.
        uint stride = 1u << min(2u * level, uint(findMSB(count / uint(uNearPoints))));
        uint span = uint(uNearPoints) * stride;
        uint rank = vplRanks[vpl];
        uint start = min(rank > span / 2u ? rank - span / 2u : 0u, count - span);
        uint jitter = hashUint(vpl * 2654435761u ^ i * 2246822519u ^ uSeed) & (stride - 1u);
        pointIndex = mortonOrder[start + i * stride + jitter].y;
        radius = uNearRadius * sqrt(float(stride));
        maxRadius = NEAR_SPLAT_RADIUS;
    } else {
        uint offset = min(uint(hashFloat(vpl * 2654435761u ^ uSeed) * float(count)), count - 1u);
        pointIndex = offset + j;  // j < points per ISM <= point count: one wrap at most
        if (pointIndex >= count) pointIndex -= count;
        pointIndex = ismPoints[pointIndex];
        radius = uFarRadius;
        maxRadius = FAR_SPLAT_RADIUS;
    }
    vec3 q = scenePoints[pointIndex].xyz;
    vec3 m = pointNormals[pointIndex].xyz;

    vec3 o = light.position.xyz;
    vec3 n = light.normal.xyz;
    vec2 uv;
    float dist, cosToNormal;
    if (!paraboloidProject(o, n, q, uv, dist, cosToNormal)) return;
    ivec2 origin = ismTileOrigin(int(vpl), uTilesPerRow, uTileSize);
    ivec2 centre = ismTexelInTile(uv, uTileSize);
    ivec2 own = origin + centre;
    atomicMin(ismWords[own.y * uAtlasWidth + own.x], ismDepthWord(dist * uDepthScale, false));

    // The disk's footprint: angular radius r/d, and d(uv)/d(angle) = 1 / (1 + cos) on the paraboloid.
    float radiusTexels = radius / dist * float(uTileSize) * 0.5 / (1.0 + cosToNormal);
    int h = min(int(radiusTexels + 0.5), maxRadius);
    // Seen edge-on (its minor axis under half a texel) a disk adds no texel centre to its own.
    if (h == 0 || radiusTexels * abs(dot(m, q - o)) < 0.5 * dist) return;
    ivec2 lo = max(centre - h, ivec2(0));
    ivec2 hi = min(centre + h, ivec2(uTileSize - 1));
    // In the VPL's frame (t, b, n) texel st looks along W = (2 st, 1 - |st|^2), whose length is
    // 1 + |st|^2 (the inverse of paraboloidUv): its ray meets the disk's plane at
    // W * planeDistance / (m . W).
    vec3 t, b;
    vplBasis(n, t, b);
    vec3 ml = vec3(dot(m, t), dot(m, b), dot(m, n));
    vec3 ql = vec3(dot(q - o, t), dot(q - o, b), dot(q - o, n));
    float planeDistance = dot(ml, ql);
    float radius2 = radius * radius;
    // One test and one guarded atomic per texel, not a chain of continues: llvmpipe ran the loop 5%
    // faster so (the splat of Sibenik's fresh VPLs at 256x256: 160 -> 152 ms), the same words.
    for (int y = lo.y; y <= hi.y; ++y) {
        for (int x = lo.x; x <= hi.x; ++x) {
            vec2 st = (vec2(x, y) + 0.5) / float(uTileSize) * 2.0 - 1.0;
            float s2 = dot(st, st);
            vec3 w = vec3(2.0 * st, 1.0 - s2);
            float facing = dot(ml, w);
            bool faces = abs(facing) >= 1e-6;
            float along = planeDistance / (faces ? facing : 1.0);  // in units of |W|
            vec3 offset = along * w - ql;
            bool hit = s2 < 1.0 && !(x == centre.x && y == centre.y) && faces && along > 0.0
                && dot(offset, offset) <= radius2;
            if (hit) {
                ivec2 texel = origin + ivec2(x, y);
                float depth = along * (1.0 + s2) * uDepthScale;
                atomicMin(ismWords[texel.y * uAtlasWidth + texel.x], ismDepthWord(depth, false));
            }
        }
    }
}
#endif
