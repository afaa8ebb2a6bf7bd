// Ceiling of the ISM splat (renderer/tools/throughput.py): the same invocation count, each one atomicMin at
// a hashed word of the atlas, the projection and the footprint loop removed.
#include "common.glsl"

layout(local_size_x = ISM_SPLAT_LOCAL_SIZE) in;
layout(std430, binding = 2) buffer IsmWords { uint ismWords[]; };
uniform uint uWords;
uniform uint uInvocations;

void main() {
    uint g = gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x;
    if (g >= uInvocations) return;
    atomicMin(ismWords[min(uint(hashFloat(g) * float(uWords)), uWords - 1u)], g);  // no integer division
}
