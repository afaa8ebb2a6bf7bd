// Depth-only spot shadow map; alpha-tested surfaces cast no shadow where they are cut out.
#include "material.glsl"
in vec3 vPosition;
in vec3 vNormal;
in vec2 vUV;
// CUTOUT 0 (opaque materials) has no discard, so llvmpipe keeps its early depth test.
void main() {
#if CUTOUT
    if (surfaceAlbedo(vUV).a < 0.5) discard;
#endif
}
