// The Z-curve (Morton order) over a square power-of-two texture: index m -> texel (x, y) with x in the
// even bits of m and y in the odd ones. Consecutive runs of indices are compact 2D regions, which is
// what makes runs of the curve good VPL strata.
uint compactBits(uint v) {
    v &= 0x55555555u;
    v = (v ^ (v >> 1)) & 0x33333333u;
    v = (v ^ (v >> 2)) & 0x0f0f0f0fu;
    v = (v ^ (v >> 4)) & 0x00ff00ffu;
    v = (v ^ (v >> 8)) & 0x0000ffffu;
    return v;
}

ivec2 mortonTexel(uint m) { return ivec2(compactBits(m), compactBits(m >> 1)); }

// The RSM atlas as one curve: index m is texel m mod S^2 (Morton order) of tile m / S^2, tiles of S
// texels row by row. Strata along it never straddle more than two neighbouring tiles' runs.
ivec2 rsmAtlasTexel(uint m, int tileSize, int tilesPerRow) {
    uint perTile = uint(tileSize * tileSize);
    int tile = int(m / perTile);
    return ivec2(tile % tilesPerRow, tile / tilesPerRow) * tileSize + mortonTexel(m % perTile);
}
