// Depth-only spot shadow map; alpha-tested surfaces cast no shadow where they are cut out.
#include "material.glsl"
in vec3 vPosition;
in vec3 vNormal;
in vec2 vUV;
uniform bool uCutout;  // false for materials without cut-outs: no texture fetch at all
void main() {
    if (uCutout && surfaceAlbedo(vUV).a < 0.5) discard;
}
