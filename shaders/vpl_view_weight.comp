// vpl_sampling "view": each candidate VPL's unoccluded contribution to what the camera sees, summed over
// a grid of G-buffer probes: luminance flux x albedo x cos at the VPL x cos at the probe / max(d^2,
// r_min^2), the gather's own form. No visibility (the ISMs are made after the VPLs are chosen), so it is an importance for
// resampling (renderer/passes/vpl.py), never an estimate: a VPL facing away from everything in view (a
// sunlit roof's outside over a nave) weighs nothing, one on a floor the sun reaches through a window
// weighs much.
#include "common.glsl"

layout(local_size_x = 64) in;

layout(std430, binding = 0) readonly buffer Candidates { Vpl candidates[]; };
layout(std430, binding = 1) writeonly buffer Weights { float weights[]; };

uniform sampler2D gbufferPosition;
uniform sampler2D gbufferNormal;
uniform sampler2D gbufferAlbedo;
uniform int uCandidates;
uniform int uProbes;     // probes per side of the grid
uniform ivec2 uScreen;   // the G-buffer's size, pixels
uniform float uRMin2;    // the gather's clamp, squared (m^2)

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= uint(uCandidates)) return;
    Vpl light = candidates[i];
    float flux = luminance(light.flux.rgb);
    float sum = 0.0;
    if (light.position.w > 0.0 && flux > 0.0) {
        for (int y = 0; y < uProbes; ++y) {
            for (int x = 0; x < uProbes; ++x) {
                ivec2 pixel = ((2 * ivec2(x, y) + 1) * uScreen) / (2 * uProbes);
                vec4 position = texelFetch(gbufferPosition, pixel, 0);
                vec3 d = position.xyz - light.position.xyz;
                float d2 = dot(d, d);
                float lightDotD = dot(light.normal.xyz, d);  // |d| cos: over d^2 max(d^2, r_min^2), cos cos / max
                float probeDotD = -dot(texelFetch(gbufferNormal, pixel, 0).xyz, d);
                bool seen = position.w > 0.0 && lightDotD > 0.0 && probeDotD > 0.0 && d2 > 0.0;
                float albedo = luminance(texelFetch(gbufferAlbedo, pixel, 0).rgb);
                sum += seen ? albedo * lightDotD * probeDotD / (d2 * max(d2, uRMin2)) : 0.0;
            }
        }
    }
    weights[i] = flux * sum;
}
