// Pull-push hole filling (Marroquim et al. 2007) on the ISM atlas. Holes hold -1. Every level keeps
// the tile grid (tile size S >> level) and every read is clamped to the texel's own tile, so no
// depth bleeds between the ISMs of different VPLs. Each invocation owns one coarse texel and its
// 2x2 fine texels (a quarter of the invocations of a texel-per-invocation scheme).
//   STAGE_PULL:  fine level k -> coarse k+1, the mean of the valid texels of each 2x2 block. With
//                FROM_WORDS the fine level is the splat's word buffer: it is resolved into ism.raw
//                on the way (the splat empties the words before it splats: ism_splat.py).
//   STAGE_PUSH:  holes of fine level k take the bilinear value of the filled coarse level k+1
//                (weights 9/16, 3/16, 3/16, 1/16 of the four nearest coarse texels of the tile).
//   RESOLVE_ONLY (with STAGE_PULL, FROM_WORDS and TILE_LIST): the listed tiles' words resolved into
//                ism.filled, no pyramid: ISMs without points (every surface drawn exactly) have no gaps
//                to fill, only holes where nothing is, which the depth test takes as unoccluded. With
//                every tile splatted the words are copied instead, and ism.raw is a copy (pullpush.py).
//   TILE_LIST:   only the listed tiles (a stream's persisting VPLs keep the rest): z indexes the list,
//                (x, y) the coarse texel within that tile.
#include "records.glsl"
#include "common.glsl"

layout(local_size_x = PULLPUSH_LOCAL_SIZE, local_size_y = PULLPUSH_LOCAL_SIZE) in;

#if STAGE_PULL
#if FROM_WORDS
layout(std430, binding = 0) readonly buffer IsmWords { uint ismWords[]; };
#if !RESOLVE_ONLY
layout(r32f, binding = 0) uniform writeonly image2D outRaw;
#endif
uniform int uAtlasWidth;
#else
layout(r32f, binding = 0) uniform readonly image2D inFine;
#endif
#if RESOLVE_ONLY
layout(r32f, binding = 1) uniform writeonly image2D outFilled;
#else
layout(r32f, binding = 1) uniform writeonly image2D outCoarse;
#endif
#else
layout(r32f, binding = 0) uniform readonly image2D inFine;    // level k before push (holes = -1)
layout(r32f, binding = 1) uniform readonly image2D inCoarse;  // level k+1, filled
layout(r32f, binding = 2) uniform writeonly image2D outFine;  // level k, filled
uniform int uCoarseTile;  // tile size at level k+1, a power of two
#endif
#if TILE_LIST
layout(std430, binding = 3) readonly buffer TileList { uint tileList[]; };
uniform int uTilesPerRow;
uniform int uListTile;  // tile size at the coarse level of this dispatch
#endif

void main() {
    ivec2 c = ivec2(gl_GlobalInvocationID.xy);
#if TILE_LIST
    if (any(greaterThanEqual(c, ivec2(uListTile)))) return;
    c += atlasTileOrigin(int(tileList[gl_GlobalInvocationID.z]), uTilesPerRow, uListTile);
#endif
#if STAGE_PULL
#if RESOLVE_ONLY
    if (any(greaterThanEqual(2 * c, imageSize(outFilled)))) return;
#else
    if (any(greaterThanEqual(c, imageSize(outCoarse)))) return;
#endif
    float sum = 0.0;
    float valid = 0.0;
    for (int i = 0; i < 4; ++i) {
        ivec2 f = 2 * c + ivec2(i & 1, i >> 1);
#if FROM_WORDS
        float d = uintBitsToFloat(ismWords[uint(f.y * uAtlasWidth + f.x)]);  // -1: ISM_EMPTY_WORD
#if RESOLVE_ONLY
        imageStore(outFilled, f, vec4(d));
#else
        imageStore(outRaw, f, vec4(d));
#endif
#else
        float d = imageLoad(inFine, f).r;
#endif
        if (d >= 0.0) {
            sum += d;
            valid += 1.0;
        }
    }
#if !RESOLVE_ONLY
    imageStore(outCoarse, c, vec4(valid > 0.0 ? sum / valid : -1.0));
#endif
#else
    if (any(greaterThanEqual(c, imageSize(inCoarse)))) return;
    ivec2 tileOrigin = c & ~(uCoarseTile - 1);  // tile sizes are powers of two: no integer division
    ivec2 lo = tileOrigin;
    ivec2 hi = tileOrigin + uCoarseTile - 1;
    float centre = imageLoad(inCoarse, c).r;
    for (int i = 0; i < 4; ++i) {
        ivec2 quadrant = ivec2(i & 1, i >> 1);
        ivec2 f = 2 * c + quadrant;
        float d = imageLoad(inFine, f).r;
        if (d < 0.0) {
            ivec2 toward = quadrant * 2 - 1;  // the fine texel's side of the coarse texel
            ivec2 other = clamp(c + toward, lo, hi);
            float c10 = imageLoad(inCoarse, ivec2(other.x, c.y)).r;
            float c01 = imageLoad(inCoarse, ivec2(c.x, other.y)).r;
            float c11 = imageLoad(inCoarse, other).r;
            d = (9.0 * centre + 3.0 * c10 + 3.0 * c01 + c11) / 16.0;
            if (min(min(centre, c10), min(c01, c11)) < 0.0) d = centre;  // an empty tile stays empty
            d = uintBitsToFloat(ismDepthWord(d, false));  // a fill is never an exact depth (common.glsl)
        }
        imageStore(outFine, f, vec4(d));
    }
#endif
}
