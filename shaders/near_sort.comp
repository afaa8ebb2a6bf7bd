// Each near-field bin's list in VPL order, one invocation per bin. near_bins.comp appends a bin's VPLs
// in the order its atomics land, which the rasteriser's threads interleave differently from run to
// run; the near field sums a pixel's list in that order, so without this the same request came out an
// ULP apart in another process (Sibenik at 512x512 with 1024 VPLs). The lists are short and nearly in
// order already (work groups run in VPL order), so an insertion sort in place does.
#include "common.glsl"
#include "near.glsl"

layout(local_size_x = 64) in;

void main() {
    int tile = int(gl_GlobalInvocationID.x);
    if (tile >= uTiles.x * uTiles.y) return;
    uint count = nearBins[tile];
    if (count > uint(NEAR_TILE_CAPACITY)) return;  // an overflowed bin is not drawn
    int list = nearList(tile);
    int n = int(count);
    // In the invocation's own memory: the storage buffer is read and written lane by lane on llvmpipe.
    uint sorted[NEAR_TILE_CAPACITY];
    for (int j = 0; j < n; ++j) {
        uint vpl = nearBins[list + j];
        int i = j - 1;
        for (; i >= 0 && sorted[i] > vpl; --i) sorted[i + 1] = sorted[i];
        sorted[i + 1] = vpl;
    }
    for (int j = 0; j < n; ++j) nearBins[list + j] = sorted[j];
}
