// Equal-flux VPL strata: the RSM's luminance flux L along the Morton curve (rsm_flux_cdf.comp) is cut
// into vpl_count intervals [i L / N, (i + 1) L / N). VPL i sits on the texel where the running sum
// passes (i + u_i) L / N (u_i: a fixed per-VPL random number, rotated per accumulated sample) and
// carries its interval's RGB flux, so the VPL flux sums to the RSM flux exactly and no VPL is spent
// where the RSM is dark (outside the spot's cone, in shadow). A texel cut by an interval boundary
// gives each side its share in proportion to luminance.
#include "common.glsl"
#include "morton.glsl"

layout(local_size_x = 64) in;

layout(std430, binding = 0) writeonly buffer VplLights { Vpl vplLights[]; };
layout(std430, binding = 1) readonly buffer FluxCdf { vec4 cdf[]; };

uniform sampler2D rsmPosition;
uniform sampler2D rsmNormal;
uniform int uRsmSize;
uniform int uRsmTilesPerRow;
uniform int uRsmViews;  // tiles in the atlas
uniform int uVplCount;  // VPLs per generation (renderer: vpl_count)
uniform uint uSeed;
uniform float uRotation;  // accumulation: sample s shifts every u by s * golden ratio (mod 1)

// The first texel whose running luminance exceeds q (q < the total): cdf[m - 1].a <= q < cdf[m].a,
// so that texel is lit.
uint texelAbove(float q, uint texels) {
    uint low = 0u, high = texels - 1u;
    while (low < high) {
        uint middle = (low + high) / 2u;
        if (cdf[middle].a > q) high = middle;
        else low = middle + 1u;
    }
    return low;
}

// The RGB flux of the curve up to running luminance q, the texel at the cut split by luminance.
vec3 fluxUpTo(float q, uint texels) {
    if (q <= 0.0) return vec3(0.0);
    if (q >= cdf[texels - 1u].a) return cdf[texels - 1u].rgb;
    uint m = texelAbove(q, texels);
    vec4 before = m > 0u ? cdf[m - 1u] : vec4(0.0);
    vec4 after = cdf[m];
    float share = (q - before.a) / (after.a - before.a);
    return before.rgb + share * (after.rgb - before.rgb);
}

void main() {
    uint vpl = gl_GlobalInvocationID.x;
    if (vpl >= uint(uVplCount)) return;
    uint texels = uint(uRsmViews * uRsmSize * uRsmSize);
    float total = cdf[texels - 1u].a;
    Vpl light;
    light.position = vec4(0.0);
    light.normal = vec4(0.0, 0.0, 1.0, 0.0);
    light.flux = vec4(0.0);
    if (total > 0.0) {
        float count = float(uVplCount);
        float u = fract(hashFloat(vpl ^ hashUint(uSeed)) + uRotation);
        float low = total * (float(vpl) / count);
        float high = vpl + 1u == uint(uVplCount) ? total : total * (float(vpl + 1u) / count);
        float q = min(total * ((float(vpl) + u) / count), high);
        ivec2 texel = rsmAtlasTexel(texelAbove(min(q, total * 0.99999994), texels), uRsmSize, uRsmTilesPerRow);
        light.position = vec4(texelFetch(rsmPosition, texel, 0).xyz, 1.0);
        light.normal = vec4(normalize(texelFetch(rsmNormal, texel, 0).xyz), 0.0);
        light.flux = vec4(fluxUpTo(high, texels) - fluxUpTo(low, texels), 0.0);
    }
    vplLights[vpl] = light;
}
