// The scene's largest triangles into every VPL's paraboloid ISM, exactly, after the point splat
// (ism_splat.comp) and before the pull-push: an invocation handles large triangle j of VPL i.
//
// Why: a wall that spans metres stands for a handful of points in each ISM, so from a VPL near it the
// pull-push fills the gaps between them with whatever lies behind it, and light leaks through the
// one-layer shells of real scenes (the sunlit Sibenik: 16% of the pair weight falsely visible, 4.5%
// with its 2048 largest triangles drawn exactly and their texels' depth test, ism.glsl). The few
// large triangles cover most of the area; the many small ones stay points, as the method has them,
// and get every point (ism_splat.comp).
//
// Each texel of the triangle's footprint takes the depth where its ray meets the triangle (a ray-
// triangle test at the texel centre, as the disks' ray-plane test), so coverage and depth are exact
// at the texel centres the lookup reads. The footprint is the exact box of the triangle clipped to the
// hemisphere: the paraboloid map is a stereographic projection, so a straight edge maps to a circular arc.
// Invocation (j, i) lies along (x, y), or (y, x) with VPLS_ALONG_X: see main().
#include "common.glsl"
#include "ism.glsl"

layout(local_size_x = ISM_SPLAT_LOCAL_SIZE) in;

uniform sampler2D vplTexels;  // vpl.lights, a row per VPL (renderer/passes/ism_splat.py)
layout(std430, binding = 2) buffer IsmWords { uint ismWords[]; };
#if TILE_LIST
layout(std430, binding = 3) readonly buffer TileList { uint tileList[]; };
#endif
// A row per triangle: a corner and the edges from it to the other two, world space (renderer/scenes/gpu.py).
uniform sampler2D largeTriangles;

uniform int uTotalVpls;
uniform int uVplRows;  // VPLS_ALONG_X: the VPLs this dispatch splats (all, or the entries of tileList)
uniform int uTriangleCount;  // entries of largeTriangles
uniform int uTileSize;
uniform int uTilesPerRow;
uniform int uAtlasWidth;
uniform float uDepthScale;     // 1 / scene diagonal
uniform float uPlaneEpsilon;   // metres: a VPL this close to a triangle's plane gets nothing from it

// Paraboloid coordinates of a local point above the VPL's tangent plane (ism.glsl's paraboloidUv of
// its direction).
vec2 paraboloidOf(vec3 q) {
    return q.xy / (length(q) + q.z);
}

uniform uint uFirstRow;  // the dispatch's first VPL row (ism_splat.py splats in batches of rows)

void main() {
    // Lanes next to each other run in one SIMD row on a CPU rasteriser, which loops for the largest
    // footprint among them. With few triangles (the Cornell box's 30) neighbouring VPLs share a
    // triangle and see footprints alike; with many, neighbouring triangles (in Morton order) do.
#if VPLS_ALONG_X
    uint j = gl_GlobalInvocationID.y, row = gl_GlobalInvocationID.x + uFirstRow;
    if (row >= uint(uVplRows)) return;
#else
    uint j = gl_GlobalInvocationID.x, row = gl_GlobalInvocationID.y + uFirstRow;  // < uVplRows: the dispatch's
#endif
    if (j >= uint(uTriangleCount)) return;
#if TILE_LIST
    uint vpl = tileList[row];
#else
    uint vpl = row;
#endif
    if (vpl >= uint(uTotalVpls)) return;
    Vpl light = vplFromTexels(vplTexels, int(vpl));
    if (light.position.w == 0.0) return;
    vec3 o = light.position.xyz;
    vec3 t, b;
    vplBasis(light.normal.xyz, t, b);
    vec3 n = light.normal.xyz;
    vec3 p = texelFetch(largeTriangles, ivec2(0, int(j)), 0).xyz - o,
         edge1 = texelFetch(largeTriangles, ivec2(1, int(j)), 0).xyz,
         edge2 = texelFetch(largeTriangles, ivec2(2, int(j)), 0).xyz;
    vec3 q[3];
    q[0] = vec3(dot(p, t), dot(p, b), dot(p, n));
    vec3 e1 = vec3(dot(edge1, t), dot(edge1, b), dot(edge1, n));
    vec3 e2 = vec3(dot(edge2, t), dot(edge2, b), dot(edge2, n));
    q[1] = q[0] + e1;
    q[2] = q[0] + e2;
    if (max(q[0].z, max(q[1].z, q[2].z)) <= 0.0) return;  // wholly behind the hemisphere
    vec3 plane = cross(e1, e2);
    float planeLength = length(plane);
    // A VPL on (or at the edge of) the triangle's plane: its rays meet the plane only at grazing
    // angles, and a VPL lying on this very triangle must not occlude its own hemisphere.
    if (planeLength <= 0.0 || abs(dot(plane, q[0])) <= uPlaneEpsilon * planeLength) return;

    // The triangle clipped to the hemisphere (z >= 0): at most four corners.
    vec3 corner[4];
    int corners = 0;
    for (int k = 0; k < 3; ++k) {
        vec3 a = q[k], c = q[(k + 1) % 3];
        if (a.z >= 0.0) corner[corners++] = a;
        if ((a.z >= 0.0) != (c.z >= 0.0)) corner[corners++] = mix(a, c, a.z / (a.z - c.z));
    }
    // Its footprint: the box of its edges' images, each an arc of a circle (a great circle's image),
    // with the circle's extreme points where they lie on the arc.
    vec2 lo = vec2(1.0), hi = vec2(-1.0);
    for (int k = 0; k < corners; ++k) {
        vec3 a = corner[k], c = corner[(k + 1) % corners];
        vec2 ua = paraboloidOf(a);
        lo = min(lo, ua);
        hi = max(hi, ua);
        vec3 axis = cross(a, c);
        float axisLength = length(axis);
        if (axisLength <= 0.0 || abs(axis.z) < 1e-6 * axisLength) continue;  // a line through the centre
        vec2 centre = axis.xy / axis.z;
        float radius = axisLength / abs(axis.z);
        for (int e = 0; e < 4; ++e) {
            vec2 p = centre + radius * vec2(e == 0 ? 1.0 : e == 1 ? -1.0 : 0.0, e == 2 ? 1.0 : e == 3 ? -1.0 : 0.0);
            vec3 d = vec3(2.0 * p, 1.0 - dot(p, p));  // the direction p is the image of (unnormalised)
            if (dot(cross(a, d), axis) >= 0.0 && dot(cross(d, c), axis) >= 0.0) {
                lo = min(lo, p);
                hi = max(hi, p);
            }
        }
    }
    lo = max(lo, vec2(-1.0));
    hi = min(hi, vec2(1.0));
    ivec2 first = max(ivec2(floor((lo * 0.5 + 0.5) * float(uTileSize))), ivec2(0));
    ivec2 last = min(ivec2(floor((hi * 0.5 + 0.5) * float(uTileSize))), ivec2(uTileSize - 1));
    ivec2 origin = ismTileOrigin(int(vpl), uTilesPerRow, uTileSize);
    // The ray W meets the triangle at barycentrics (u, v) = (W . U, W . V) / (W . D), at W . D's
    // distance A / (W . D) along W (Moeller-Trumbore with the VPL at the origin; every vector but W is
    // the same for all texels). The sign of W . D is the side of the plane the VPL is on, the same for
    // every ray, so the tests take no division.
    vec3 s = -q[0];
    vec3 toU = cross(e2, s), toV = cross(s, e1), toD = -plane;
    float along = dot(e2, toV);
    // The sign W . D has before this, for any W that meets the plane in front of the VPL; after it,
    // `along` is |s . plane|, positive past the plane test above.
    float side = dot(s, plane) > 0.0 ? 1.0 : -1.0;
    toU *= side;
    toV *= side;
    toD *= side;
    along *= side;
    for (int y = first.y; y <= last.y; ++y) {
        for (int x = first.x; x <= last.x; ++x) {
            vec2 st = (vec2(x, y) + 0.5) / float(uTileSize) * 2.0 - 1.0;
            float s2 = dot(st, st);
            // Texel st looks along W = (2 st, 1 - |st|^2), of length 1 + |st|^2 (ism_splat.comp).
            vec3 w = vec3(2.0 * st, 1.0 - s2);
            float d = dot(w, toD), u = dot(w, toU), v = dot(w, toV);
            if (s2 < 1.0 && d > 0.0 && u >= 0.0 && v >= 0.0 && u + v <= d) {
                ivec2 at = origin + ivec2(x, y);
                atomicMin(ismWords[at.y * uAtlasWidth + at.x], ismDepthWord(along / d * (1.0 + s2) * uDepthScale, true));
            }
        }
    }
}
