// The scene's long triangles for the exact maps, as patches: each corner, whether the edge opposite
// it is shared with a short triangle, and its instance's VPL handed on to ir_shadow.tesc.
layout(location = 0) in vec3 inPosition;
layout(location = 1) in float inEdgeKept;  // 1: the edge opposite this corner stays one chord

uniform int uFirstVpl;  // the draw's first VPL: instance i draws VPL uFirstVpl + i (ir_shadow.py's batches)

out vec3 vCorner;
out float vEdgeKept;
flat out int vVpl;

void main() {
    vCorner = inPosition;
    vEdgeKept = inEdgeKept;
    vVpl = uFirstVpl + gl_InstanceID;
}
