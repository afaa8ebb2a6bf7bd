// Reflective shadow map (Dachsbacher & Stamminger 2005), one tile per light view: per texel p the
// world position, the normal and the reflected flux Phi_p = rho_p times the flux the light sends
// through the texel: I f(theta_p) dOmega_p with dOmega_p = a cos^3(alpha) for a perspective view
// (a: the texel's area on the image plane at distance 1; the spot's axis is the view axis, so
// theta_p = alpha), E A_p for an orthographic one (A_p: the texel's area across the light).
#include "common.glsl"
#include "lights.glsl"
#include "material.glsl"

uniform int uLight;             // the light of this view
uniform ivec2 uTileOrigin;      // texels
uniform float uTileSize;        // texels
uniform int uOrthographic;
uniform float uTanHalfFov;      // perspective
uniform vec2 uExtent;           // orthographic: metres across the tile

in vec3 vPosition;
in vec3 vNormal;
in vec2 vUV;

layout(location = 0) out vec4 outPosition;  // xyz metres, w = 1 where geometry is
layout(location = 1) out vec4 outNormal;    // facing the light
layout(location = 2) out vec4 outFlux;      // rgb W

void main() {
    vec4 albedo = surfaceAlbedo(vUV);
#if CUTOUT
    if (albedo.a < 0.5) discard;  // only in the cut-out variant: a discard disables early depth testing
#endif
    vec3 flux;
    vec3 towardLight;
    if (uOrthographic != 0) {
        float texelArea = uExtent.x * uExtent.y / (uTileSize * uTileSize);
        flux = uLightIntensity[uLight] * texelArea;
        towardLight = -uLightAxis[uLight];
    } else {
        vec2 ndc = (gl_FragCoord.xy - vec2(uTileOrigin)) / uTileSize * 2.0 - 1.0;
        vec2 imagePlane = ndc * uTanHalfFov;
        float cosAlpha = inversesqrt(1.0 + dot(imagePlane, imagePlane));
        float texelWidth = 2.0 * uTanHalfFov / uTileSize;
        float solidAngle = texelWidth * texelWidth * cosAlpha * cosAlpha * cosAlpha;
        flux = uLightIntensity[uLight] * (emissionFalloff(uLight, preciseAcos(cosAlpha)) * solidAngle);
        towardLight = uLightPosition[uLight] - vPosition;
    }
    outPosition = vec4(vPosition, 1.0);
    outNormal = vec4(faceToward(vNormal, vPosition, vPosition + towardLight), 0.0);
    outFlux = vec4(albedo.rgb * flux, 1.0);
}
