// The flux of VPL generation g >= 1 (Ritschel et al. 2008): VPL j on a cloud point x_j with normal n_j
// gathers the irradiance the previous generation delivers, with its visibility,
//   E_j = sum_i Phi_i / pi max(0, n_i . w) max(0, -n_j . w) V_i(x_j) / max(r^2, r_min^2),
// and reflects Phi_j = rho_j E_j A / N: the surface area A of the cloud over the N VPLs of the
// generation, so the generation carries the flux that the one before delivers to the scene's
// surfaces times their albedo (in expectation over the area-uniform points). A VPL emits on its
// surface's normal side, the side its ISM was splatted for.
#include "common.glsl"
#include "ism.glsl"

layout(local_size_x = 64) in;

layout(std430, binding = 0) buffer VplAll { Vpl vpls[]; };
layout(std430, binding = 4) readonly buffer PointAlbedos { vec4 pointAlbedos[]; };
uniform sampler2D vplTexels;  // vpls as the generation before left them (records.py: the loop's loads)

uniform int uFirst;        // the first VPL of this generation
uniform int uVplCount;     // VPLs per generation
uniform float uRMin2;
uniform float uAreaPerVpl; // A / N, m^2

#if VISIBILITY
uniform sampler2D visibilityAtlas;
uniform int uTileSize;
uniform int uTilesPerRow;
uniform float uDepthScale;
uniform float uDepthBias;
#endif

void main() {
    int j = uFirst + int(gl_GlobalInvocationID.x);
    if (int(gl_GlobalInvocationID.x) >= uVplCount) return;
    Vpl me = vpls[j];
    if (me.position.w == 0.0) return;
    vec3 x = me.position.xyz;
    vec3 n = me.normal.xyz;
    vec3 irradiance = vec3(0.0);
    for (int i = uFirst - uVplCount; i < uFirst; ++i) {
        Vpl light = vplFromTexels(vplTexels, i);
        vec3 d = x - light.position.xyz;
        float r2 = dot(d, d);
        vec3 w = d * inversesqrt(max(r2, 1e-20));
        float cosLight = dot(light.normal.xyz, w);
        float cosReceiver = -dot(n, w);
        if (light.position.w == 0.0 || cosLight <= 0.0 || cosReceiver <= 0.0) continue;
        float visibility = 1.0;
#if VISIBILITY
        vec2 uv;
        float dist, cosToNormal;
        visibility = paraboloidProject(light.position.xyz, light.normal.xyz, x, uv, dist, cosToNormal)
            ? ismDepthTest(visibilityAtlas, i, uv, dist, cosToNormal, cosReceiver, uTileSize, uTilesPerRow,
                           uDepthScale, uDepthBias)
            : 0.0;
#endif
        irradiance += light.flux.rgb * (INV_PI * cosLight * cosReceiver * visibility / max(r2, uRMin2));
    }
    vec3 albedo = pointAlbedos[uint(me.flux.w)].rgb;
    vpls[j].flux = vec4(albedo * irradiance * uAreaPerVpl, me.flux.w);
}
