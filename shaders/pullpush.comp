// Pull-push hole filling (Marroquim et al. 2007) on the ISM atlas, one dispatch per level.
// Holes hold -1. Every level keeps the tile grid (tile size S >> level), and every read is clamped to
// the texel's own tile, so no depth bleeds between the ISMs of different VPLs.
//   STAGE_RESOLVE: splat words -> level 0 depths; resets the words to "empty" for the next frame.
//   STAGE_PULL:    level k -> k+1, each texel the mean of the valid texels of its 2x2 block.
//   STAGE_PUSH:    holes of level k take the bilinear value of the filled level k+1.
layout(local_size_x = 16, local_size_y = 16) in;

#define EMPTY_WORD 0xffffffffu

#if STAGE_RESOLVE
layout(std430, binding = 0) buffer IsmWords { uint ismWords[]; };
layout(r32f, binding = 0) uniform writeonly image2D outLevel;
uniform int uAtlasWidth;
#elif STAGE_PULL
layout(r32f, binding = 0) uniform readonly image2D inFine;
layout(r32f, binding = 1) uniform writeonly image2D outCoarse;
#else
layout(r32f, binding = 0) uniform readonly image2D inFine;    // level k before push (holes = -1)
layout(r32f, binding = 1) uniform readonly image2D inCoarse;  // level k+1, filled
layout(r32f, binding = 2) uniform writeonly image2D outFine;  // level k, filled
uniform int uTileSizeFine;  // tile size at level k
#endif

void main() {
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
#if STAGE_RESOLVE
    ivec2 size = imageSize(outLevel);
    if (any(greaterThanEqual(p, size))) return;
    uint index = uint(p.y * uAtlasWidth + p.x);
    uint word = ismWords[index];
    ismWords[index] = EMPTY_WORD;
    imageStore(outLevel, p, vec4(word == EMPTY_WORD ? -1.0 : uintBitsToFloat(word)));
#elif STAGE_PULL
    ivec2 size = imageSize(outCoarse);
    if (any(greaterThanEqual(p, size))) return;
    float sum = 0.0;
    float valid = 0.0;
    for (int i = 0; i < 4; ++i) {
        float d = imageLoad(inFine, 2 * p + ivec2(i & 1, i >> 1)).r;
        if (d >= 0.0) {
            sum += d;
            valid += 1.0;
        }
    }
    imageStore(outCoarse, p, vec4(valid > 0.0 ? sum / valid : -1.0));
#else
    ivec2 size = imageSize(outFine);
    if (any(greaterThanEqual(p, size))) return;
    float d = imageLoad(inFine, p).r;
    if (d < 0.0) {
        // Bilinear weights 9/16, 3/16, 3/16, 1/16 from the four nearest coarse texels of this tile.
        int coarseTile = max(uTileSizeFine / 2, 1);
        ivec2 tileOrigin = (p / uTileSizeFine) * coarseTile;
        ivec2 base = p / 2;
        ivec2 step = ivec2((p.x & 1) == 1 ? 1 : -1, (p.y & 1) == 1 ? 1 : -1);
        ivec2 lo = tileOrigin;
        ivec2 hi = tileOrigin + coarseTile - 1;
        ivec2 other = clamp(base + step, lo, hi);
        float c00 = imageLoad(inCoarse, base).r;
        float c10 = imageLoad(inCoarse, ivec2(other.x, base.y)).r;
        float c01 = imageLoad(inCoarse, ivec2(base.x, other.y)).r;
        float c11 = imageLoad(inCoarse, other).r;
        d = (9.0 * c00 + 3.0 * c10 + 3.0 * c01 + c11) / 16.0;
        if (min(min(c00, c10), min(c01, c11)) < 0.0) d = c00;  // an empty tile stays empty
    }
    imageStore(outFine, p, vec4(d));
#endif
}
