// Diagnostic: ISM visibility of query points from given VPLs, with the very lookup of indirect.frag
// (ism.glsl, same bias, no jitter). Used to check ISMs against exact ray casts.
#include "common.glsl"
#include "ism.glsl"

layout(local_size_x = ISM_QUERY_LOCAL_SIZE) in;
// Per query: xyz point, w VPL id (as a float: exact up to 2^24, and no denormal int bits to flush);
// then xyz the receiver's normal.
layout(std430, binding = 0) readonly buffer Queries { vec4 queries[]; };
layout(std430, binding = 1) readonly buffer VplLights { Vpl vplLights[]; };
layout(std430, binding = 2) writeonly buffer Results { uint results[]; };

uniform sampler2D ismFilled;
uniform int uQueryCount;
uniform int uTileSize;
uniform int uTilesPerRow;
uniform float uDepthScale;
uniform float uDepthBias;

void main() {
    uint q = gl_GlobalInvocationID.x;
    if (q >= uint(uQueryCount)) return;
    int vpl = int(queries[2u * q].w);
    vec3 point = queries[2u * q].xyz;
    vec3 normal = queries[2u * q + 1u].xyz;
    Vpl light = vplLights[vpl];
    vec2 uv;
    float dist, cosToNormal;
    uint visible = 0u;
    if (paraboloidProject(light.position.xyz, light.normal.xyz, point, uv, dist, cosToNormal)) {
        float cosReceiver = -dot(normal, normalize(point - light.position.xyz));
        float test = ismDepthTest(ismFilled, vpl, uv, dist, cosToNormal, cosReceiver, uTileSize, uTilesPerRow,
                                  uDepthScale, uDepthBias);
        visible = test > 0.0 ? 1u : 0u;
    }
    results[q] = visible;
}
