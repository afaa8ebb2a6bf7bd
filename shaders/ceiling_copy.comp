// Ceiling of pull-push (renderer/tools/throughput.py): one imageLoad and one imageStore per texel of an r32f
// image, the pyramid's arithmetic and tile clamping removed.
#include "records.glsl"

layout(local_size_x = PULLPUSH_LOCAL_SIZE, local_size_y = PULLPUSH_LOCAL_SIZE) in;
layout(r32f, binding = 0) uniform readonly image2D source;
layout(r32f, binding = 1) uniform writeonly image2D target;

void main() {
    ivec2 c = ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThanEqual(c, imageSize(target)))) return;
    imageStore(target, c, imageLoad(source, c) + 1.0);
}
