// A piece of a split long triangle (ir_shadow.tesc) projected into its VPL's tile. The split points
// are spaced by angle, not along the triangle: the tessellator's barycentric point (x, y, z) weights
// the corners' directions from the VPL, w = x a/|a| + y b/|b| + z c/|c|, and the triangle is met
// along w, at o + (x a/|a| + y b/|b| + z c/|c|) / (x/|a| + y/|b| + z/|c|). (Spaced along the
// triangle, a wall a centimetre from its VPL kept a first piece of 50 degrees whatever the level.)
// On an edge that point depends only on the edge's two corners, so the triangles sharing it meet;
// the corners are the triangle's own.
#include "ir_project.glsl"

layout(triangles, equal_spacing, ccw) in;

in vec3 tCorner[];
flat in int tVpl[];

void main() {
    vec3 p = gl_TessCoord;
    vec3 position;
    if (p.x == 1.0 || p.y == 1.0 || p.z == 1.0) {
        position = p.x == 1.0 ? tCorner[0] : p.y == 1.0 ? tCorner[1] : tCorner[2];
    } else {
        vec3 o = vplLights[tVpl[0]].position.xyz;
        vec3 a = tCorner[0] - o, b = tCorner[1] - o, c = tCorner[2] - o;
        vec3 weight = p / max(vec3(length(a), length(b), length(c)), vec3(1e-7));
        position = o + (weight.x * a + weight.y * b + weight.z * c) / (weight.x + weight.y + weight.z);
    }
    irProject(tVpl[0], position);
}
