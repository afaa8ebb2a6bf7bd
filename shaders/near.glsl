// The near field's shared parts (renderer/passes/near_field.py): R_i, the split weight, and the bins
// with a pixel's tile, one definition for the bins (near_bins.comp), the interleaved gather
// (indirect.frag) and the near field (near_field.frag), so the bins list exactly the VPLs whose R_i
// the gather and the near field use. Needs common.glsl (Vpl) and NEAR_TILE_* defines.
#ifndef NEAR_GLSL
#define NEAR_GLSL

layout(std430, binding = 1) buffer NearBins { uint nearBins[]; };  // counts[tiles], then the lists

uniform vec3 uEye;
uniform float uNearPixels;   // R_i in full-resolution pixels (0: no near field)
uniform float uPixelAngle;   // a full-resolution pixel's angle, 2 tan(fov_y / 2) / height
uniform ivec2 uTiles;        // bins a row, rows

float nearRadius(vec3 vplPosition) {
    return uNearPixels * uPixelAngle * distance(uEye, vplPosition);
}

float nearWeight(float r, float radius) {
    return radius > 0.0 ? 1.0 - smoothstep(0.5 * radius, radius, r) : 0.0;
}

// The bin of gathered pixel `low`.
int nearTile(ivec2 low) {
    ivec2 tile = low >> NEAR_TILE_SHIFT;  // llvmpipe has no vector integer division
    return tile.y * uTiles.x + tile.x;
}

// The first index of bin `tile`'s list in nearBins.
int nearList(int tile) {
    return uTiles.x * uTiles.y + tile * NEAR_TILE_CAPACITY;
}
#endif
