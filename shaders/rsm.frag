// Reflective shadow map (Dachsbacher & Stamminger 2005): per texel p the world position, the normal
// and the reflected flux Phi_p = rho_p I f(theta_p) dOmega_p, dOmega_p = a cos^3(alpha) for a texel of
// area a on the image plane at distance 1. theta_p = alpha: the texel's ray is the direction to x_p.
#include "common.glsl"
#include "spot.glsl"
#include "material.glsl"

uniform float uTanHalfFov;
uniform float uRsmSize;

in vec3 vPosition;
in vec3 vNormal;
in vec2 vUV;

layout(location = 0) out vec4 outPosition;  // xyz metres, w = 1 where geometry is
layout(location = 1) out vec4 outNormal;    // facing the light
layout(location = 2) out vec4 outFlux;      // rgb W

void main() {
    vec4 albedo = surfaceAlbedo(vUV);
    if (albedo.a < 0.5) discard;
    vec2 ndc = gl_FragCoord.xy / uRsmSize * 2.0 - 1.0;
    vec2 imagePlane = ndc * uTanHalfFov;
    float cosAlpha = inversesqrt(1.0 + dot(imagePlane, imagePlane));
    float texelWidth = 2.0 * uTanHalfFov / uRsmSize;
    float solidAngle = texelWidth * texelWidth * cosAlpha * cosAlpha * cosAlpha;
    float falloff = spotFalloff(preciseAcos(cosAlpha));
    outPosition = vec4(vPosition, 1.0);
    outNormal = vec4(faceToward(vNormal, vPosition, uLightPosition), 0.0);
    outFlux = vec4(albedo.rgb * uLightIntensity * (falloff * solidAngle), 1.0);
}
