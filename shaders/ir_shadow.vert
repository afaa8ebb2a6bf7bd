// Instant radiosity's exact visibility: the scene's triangles (tessellated, see SceneGpu) rasterised
// into every VPL's paraboloid depth map, one instance per VPL, into the same atlas layout as the ISMs.
// The paraboloid mapping is the ISMs' own (ism.glsl), so the gather's lookup is unchanged. Clip
// distances keep each instance inside its own tile and in front of its VPL's tangent plane.
#include "common.glsl"
#include "ism.glsl"

#define GRAZING_COS 0.02  // sin of about 1.1 degrees above the VPL's tangent plane

layout(location = 0) in vec3 inPosition;
layout(std430, binding = 0) readonly buffer VplLights { Vpl vplLights[]; };

uniform int uTileSize;
uniform int uTilesPerRow;
uniform vec2 uAtlasSize;    // texels
uniform float uDepthScale;  // 1 / scene diagonal
uniform int uFirstVpl;      // the draw's first VPL: instance i draws VPL uFirstVpl + i (ir_shadow.py's batches)

out vec3 vPosition;
flat out vec3 vVplPosition;
out float gl_ClipDistance[5];

void main() {
    int vpl = uFirstVpl + gl_InstanceID;
    Vpl light = vplLights[vpl];
    vec3 t, b;
    vec3 n = light.normal.xyz;
    vplBasis(n, t, b);
    vec3 v = inPosition - light.position.xyz;
    float dist = max(length(v), 1e-7);
    vec3 l = vec3(dot(v, t), dot(v, b), dot(v, n)) / dist;
    // Behind the tangent plane nothing is seen; max() keeps the division finite there (clipped anyway).
    vec2 uv = l.xy / max(1.0 + l.z, 1e-3);
    vec2 texel = vec2(ismTileOrigin(vpl, uTilesPerRow, uTileSize)) + (uv * 0.5 + 0.5) * float(uTileSize);
    gl_Position = vec4(texel / uAtlasSize * 2.0 - 1.0, clamp(dist * uDepthScale, 0.0, 1.0) * 2.0 - 1.0, 1.0);
    // The VPL's own surface (l.z = 0) must not be drawn: its triangles would span the whole disk, their
    // straight edges joining points on its rim. Surfaces that grazing are cut away with it.
    gl_ClipDistance[0] = light.position.w > 0.0 ? l.z - GRAZING_COS : -1.0;  // an empty stratum draws nothing
    gl_ClipDistance[1] = uv.x + 1.0;
    gl_ClipDistance[2] = 1.0 - uv.x;
    gl_ClipDistance[3] = uv.y + 1.0;
    gl_ClipDistance[4] = 1.0 - uv.y;
    vPosition = inPosition;
    vVplPosition = light.position.xyz;
}
