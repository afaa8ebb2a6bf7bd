// Camera G-buffer for deferred shading: world position, normal (w: distance to the eye), albedo.
#include "material.glsl"

uniform vec3 uEyePosition;

in vec3 vPosition;
in vec3 vNormal;
in vec2 vUV;

layout(location = 0) out vec4 outPosition;  // xyz metres, w = 1 where geometry is
layout(location = 1) out vec4 outNormal;    // xyz unit normal facing the camera, w distance to the eye
layout(location = 2) out vec4 outAlbedo;    // rgb linear albedo

void main() {
    vec4 albedo = surfaceAlbedo(vUV);
#if CUTOUT
    if (albedo.a < 0.5) discard;  // only in the cut-out variant: a discard disables early depth testing
#endif
    outPosition = vec4(vPosition, 1.0);
    outNormal = vec4(faceToward(vNormal, vPosition, uEyePosition), distance(vPosition, uEyePosition));
    outAlbedo = vec4(albedo.rgb, 1.0);
}
