// A point of the scene into VPL `vpl`'s paraboloid tile of the ir atlas, the ISMs' own mapping
// (ism.glsl), so the gather's lookup is unchanged: gl_Position, and clip distances that keep it inside
// its own tile and in front of the VPL's tangent plane. The VPL's own surface (l.z = 0) must not be
// drawn: a triangle of it next to the VPL would span the disk, its straight edges joining points of
// the rim; surfaces that grazing are cut away with it. The last vertex stage calls it:
// ir_shadow.vert for the short triangles, ir_shadow.tese for the pieces of the long ones.
#ifndef IR_PROJECT_GLSL
#define IR_PROJECT_GLSL
#include "common.glsl"
#include "ism.glsl"

#define GRAZING_COS 0.02  // sin of about 1.1 degrees above the VPL's tangent plane

layout(std430, binding = 0) readonly buffer VplLights { Vpl vplLights[]; };

uniform int uTileSize;
uniform int uTilesPerRow;
uniform vec2 uAtlasSize;    // texels
uniform float uDepthScale;  // 1 / scene diagonal

out vec3 vPosition;
flat out vec3 vVplPosition;
out float gl_ClipDistance[5];

void irProject(int vpl, vec3 position) {
    Vpl light = vplLights[vpl];
    vec3 t, b;
    vec3 n = light.normal.xyz;
    vplBasis(n, t, b);
    vec3 v = position - light.position.xyz;
    float dist = max(length(v), 1e-7);
    vec3 l = vec3(dot(v, t), dot(v, b), dot(v, n)) / dist;
    // Behind the tangent plane nothing is seen; max() keeps the division finite there (clipped anyway).
    vec2 uv = l.xy / max(1.0 + l.z, 1e-3);
    vec2 texel = vec2(ismTileOrigin(vpl, uTilesPerRow, uTileSize)) + (uv * 0.5 + 0.5) * float(uTileSize);
    gl_Position = vec4(texel / uAtlasSize * 2.0 - 1.0, clamp(dist * uDepthScale, 0.0, 1.0) * 2.0 - 1.0, 1.0);
    gl_ClipDistance[0] = light.position.w > 0.0 ? l.z - GRAZING_COS : -1.0;  // an empty stratum draws nothing
    gl_ClipDistance[1] = uv.x + 1.0;
    gl_ClipDistance[2] = 1.0 - uv.x;
    gl_ClipDistance[3] = uv.y + 1.0;
    gl_ClipDistance[4] = 1.0 - uv.y;
    vPosition = position;
    vVplPosition = light.position.xyz;
}
#endif
