// Instant radiosity's exact visibility: the scene's short triangles rasterised into every VPL's
// paraboloid depth map as they are, one instance per VPL (the long ones are patches: ir_patch.vert).
#include "ir_project.glsl"

layout(location = 0) in vec3 inPosition;
uniform int uFirstVpl;  // the draw's first VPL: instance i draws VPL uFirstVpl + i (ir_shadow.py's batches)

void main() {
    irProject(uFirstVpl + gl_InstanceID, inPosition);
}
