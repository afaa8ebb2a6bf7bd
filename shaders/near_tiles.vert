// The near field's squares (near_field.frag): six vertices per bin, a square over the bin's pixels
// where the bin lists VPLs, else a triangle pair outside the view. Most bins list none (the box at
// 512x512: 87%), so most pixels are never shaded and the texture keeps its clear value there.
#include "common.glsl"
#include "near.glsl"

uniform int uTilePixels;    // a bin's side in the target's pixels: s x NEAR_TILE (full resolution) or NEAR_TILE
uniform vec2 uTargetSize;   // the pixels drawn at: the screen's, or the gathered ones (k > 4)

flat out int vTile;

void main() {
    int tile = gl_VertexID / 6;
    int corner = gl_VertexID - 6 * tile;
    vTile = tile;
    uint count = nearBins[tile];
    if (count == 0u || count > uint(NEAR_TILE_CAPACITY)) {
        gl_Position = vec4(-2.0, -2.0, 0.0, 1.0);  // every vertex the same point off screen: no area
        return;
    }
    // corners 0..5: (0,0) (1,0) (0,1), (1,0) (1,1) (0,1)
    vec2 unit = vec2(corner == 1 || corner == 3 || corner == 4, corner == 2 || corner == 4 || corner == 5);
    vec2 pixels = (vec2(tile % uTiles.x, tile / uTiles.x) + unit) * float(uTilePixels);
    gl_Position = vec4(min(pixels, uTargetSize) / uTargetSize * 2.0 - 1.0, 0.0, 1.0);
}
