// Shared constants, the VPL record and small helpers.
const float PI = 3.14159265358979323846;
const float INV_PI = 0.31830988618379067154;

#include "records.glsl"

// The texel origin of tile `tile` in an atlas of tilesPerRow tiles a row (the shadow, RSM and ISM
// atlases). Float maths, not integer division: llvmpipe has no vector integer division and runs it
// lane by lane. (tile + 0.5) / tilesPerRow stays at least half a tile's fraction away from the next
// integer, far more than float rounding, for any tile below 2^20.
ivec2 atlasTileOrigin(int tile, int tilesPerRow, int tileSize) {
    int row = int((float(tile) + 0.5) / float(tilesPerRow));
    return ivec2(tile - row * tilesPerRow, row) * tileSize;
}

// An ISM depth carries one flag in its lowest mantissa bit (a change of one ulp): set where a large
// triangle was drawn exactly (ism_triangles.comp), clear for the points' disks and the pull-push's
// fills, so the depth test can forgive an exact texel less (ism.glsl).
uint ismDepthWord(float depth, bool exact) {
    uint word = floatBitsToUint(depth);
    return exact ? (word | 1u) : (word & ~1u);
}
bool ismDepthExact(float depth) { return (floatBitsToUint(depth) & 1u) != 0u; }

float luminance(vec3 c) { return dot(c, vec3(0.2126, 0.7152, 0.0722)); }

// PCG hash (Jarzynski & Olano 2020): well-mixed 32-bit values from an index.
uint hashUint(uint v) {
    uint state = v * 747796405u + 2891336453u;
    uint word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

float hashFloat(uint v) { return float(hashUint(v) >> 8) * (1.0 / 16777216.0); }

// acos as sqrt(1 - |c|) times a degree-7 polynomial (Abramowitz & Stegun 4.4.46, |error| <= 2e-8 rad
// in exact arithmetic; in float, a few 1e-7). llvmpipe's acos is off by up to 1.6e-4 rad, and its atan,
// used here before (3.5e-6), took 4 of the 44 ms of direct light and composition at 800x800. The
// spot falloff is linear in the angle, so its accuracy is the light's accuracy near the cutoff.
float preciseAcos(float c) {
    float x = min(abs(c), 1.0);
    float p = -0.0012624911;
    p = p * x + 0.0066700901;
    p = p * x - 0.0170881256;
    p = p * x + 0.0308918810;
    p = p * x - 0.0501743046;
    p = p * x + 0.0889789874;
    p = p * x - 0.2145988016;
    p = p * x + 1.5707963050;
    float a = sqrt(1.0 - x) * p;
    return c < 0.0 ? PI - a : a;
}
