// Each long triangle split so that every piece's edge subtends at most MAX_EDGE_DEGREES at its VPL
// (ir_shadow.tese spaces the pieces by angle): the rasteriser joins projected corners by straight
// lines where the paraboloid has arcs, and a wall a few centimetres from its VPL spans half its
// hemisphere (a light inside a closed block: the chords of its walls let the VPLs on them light the
// room). A chord of 15 degrees lies within a seventh of a 64-texel tile's texel of its arc. An edge
// shared with a short triangle (drawn as it is) stays one chord, as that triangle's, so no crack
// opens between them; long triangles sharing an edge split it alike (the same level from the same
// corners). A triangle wholly behind the VPL's tangent plane (or of an empty stratum) is dropped.
#include "common.glsl"

#define MAX_EDGE_DEGREES 15.0
#define MAX_LEVEL 64.0  // GL's least maximum tessellation level

layout(vertices = 3) out;
layout(std430, binding = 0) readonly buffer VplLights { Vpl vplLights[]; };

in vec3 vCorner[];
in float vEdgeKept[];
flat in int vVpl[];
out vec3 tCorner[];
flat out int tVpl[];

float edgeLevel(vec3 a, vec3 b, float kept) {
    if (kept > 0.5) return 1.0;
    return clamp(ceil(degrees(acos(clamp(dot(a, b), -1.0, 1.0))) / MAX_EDGE_DEGREES), 1.0, MAX_LEVEL);
}

void main() {
    tCorner[gl_InvocationID] = vCorner[gl_InvocationID];
    tVpl[gl_InvocationID] = vVpl[gl_InvocationID];
    if (gl_InvocationID != 0) return;
    Vpl light = vplLights[vVpl[0]];
    vec3 d[3];
    float front = -1.0;
    for (int i = 0; i < 3; ++i) {
        vec3 v = vCorner[i] - light.position.xyz;
        d[i] = v / max(length(v), 1e-7);
        front = max(front, dot(d[i], light.normal.xyz));
    }
    if (light.position.w == 0.0 || front <= 0.0) {
        gl_TessLevelOuter[0] = gl_TessLevelOuter[1] = gl_TessLevelOuter[2] = 0.0;  // discards the patch
        gl_TessLevelInner[0] = 0.0;
        return;
    }
    // Outer level i is the edge opposite corner i (GL 4.6, 11.2.2.1).
    float e0 = edgeLevel(d[1], d[2], vEdgeKept[0]), e1 = edgeLevel(d[2], d[0], vEdgeKept[1]),
          e2 = edgeLevel(d[0], d[1], vEdgeKept[2]);
    gl_TessLevelOuter[0] = e0;
    gl_TessLevelOuter[1] = e1;
    gl_TessLevelOuter[2] = e2;
    // The inside as finely as the whole triangle is seen, whatever its kept edges.
    gl_TessLevelInner[0] = max(max(edgeLevel(d[1], d[2], 0.0), edgeLevel(d[2], d[0], 0.0)), edgeLevel(d[0], d[1], 0.0));
}
