// VPLs as dots over the camera view (debug view "vpl.positions").
#include "common.glsl"
layout(std430, binding = 0) readonly buffer VplLights { Vpl vplLights[]; };
uniform mat4 uViewProjection;
uniform float uFluxScale;
out vec3 vColor;
void main() {
    Vpl light = vplLights[gl_VertexID];
    vColor = light.flux.rgb * uFluxScale;
    gl_PointSize = 5.0;
    gl_Position = light.position.w == 0.0 ? vec4(2.0, 2.0, 2.0, 1.0)  // culled
                                          : uViewProjection * vec4(light.position.xyz, 1.0);
}
