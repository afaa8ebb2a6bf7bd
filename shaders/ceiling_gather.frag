// Ceiling of the gather (renderer/tools/throughput.py): the same loop shape as indirect.frag, LOOP VPLs per
// pixel read from the same records' texture, with the work removed: one record load and an add per iteration
// (FETCH 1: plus one texelFetch from an atlas, the ISM lookup's memory access without its maths).
#include "common.glsl"

uniform sampler2D vplTexels;
uniform int uLoop;
uniform int uStride;
#if FETCH
uniform sampler2D atlas;
#endif

out vec4 outValue;

void main() {
    ivec2 pixel = ivec2(gl_FragCoord.xy);
    vec3 sum = vec3(0.0);
    for (int j = 0; j < uLoop; ++j) {
        int i = min(j * uStride + (pixel.x & 3), uLoop * uStride - 1);  // no integer division, as in the gather
        Vpl light = vplFromTexels(vplTexels, i);
        sum += light.position.xyz + light.normal.xyz + light.flux.rgb;  // the whole record, as the gather
#if FETCH
        sum.x += texelFetch(atlas, (pixel + ivec2(j * 13, j * 7)) & ivec2(1023), 0).r;
#endif
    }
    outValue = vec4(sum, 1.0);
}
