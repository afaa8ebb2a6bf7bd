// The world-space box of each near-field tile's full-resolution pixels (a tile of NEAR_TILE gathered
// pixels a side covers s x NEAR_TILE of them: the near field is drawn at every one), one invocation
// per tile (a serial loop: on llvmpipe a work group per tile with a shared-memory reduction took 4x as
// long), so the bins (near_bins.comp) list a VPL only where its sphere meets the box and the box is in
// front of it.
#include "common.glsl"

layout(local_size_x = 64) in;

layout(std430, binding = 2) writeonly buffer NearBounds { vec4 nearBounds[]; };  // per tile: min, max

uniform sampler2D gbufferPosition;
uniform int uScale;
uniform ivec2 uTiles;

void main() {
    int tile = int(gl_GlobalInvocationID.x);
    if (tile >= uTiles.x * uTiles.y) return;
    int side = NEAR_TILE * uScale;
    ivec2 origin = atlasTileOrigin(tile, uTiles.x, NEAR_TILE) * uScale;
    ivec2 size = textureSize(gbufferPosition, 0);
    vec3 a = vec3(1e30), b = vec3(-1e30);
    for (int y = 0; y < side; ++y) {
        for (int x = 0; x < side; ++x) {
            ivec2 pixel = origin + ivec2(x, y);
            if (any(greaterThanEqual(pixel, size))) continue;
            vec4 position = texelFetch(gbufferPosition, pixel, 0);
            if (position.w == 0.0) continue;
            a = min(a, position.xyz);
            b = max(b, position.xyz);
        }
    }
    nearBounds[2 * tile] = vec4(a, 0.0);
    nearBounds[2 * tile + 1] = vec4(b, 0.0);
}
