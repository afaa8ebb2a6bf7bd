// The compose pass: final and indirect radiance (see compose.glsl); the final view's present pass
// composes by itself instead (one full-screen pass fewer), so this runs for the indirect view and the
// slots that need it.
#include "compose.glsl"

layout(location = 0) out vec4 outFinal;
layout(location = 1) out vec4 outIndirect;

void main() {
    vec3 direct, indirect;
    composedRadiance(ivec2(gl_FragCoord.xy), direct, indirect);
    outFinal = vec4(direct + indirect, 1.0);
    outIndirect = vec4(indirect, 1.0);
}
