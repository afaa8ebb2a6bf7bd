// Later VPL generations sit on the point cloud (Ritschel et al. 2008): VPL j of generation g >= 1 takes
// point (offset_g + j) mod M of the cloud (the cloud is in random order, so a run is a random, area-
// uniform subset; each generation and accumulated sample its own offset). Its flux is left zero here:
// the bounce pass computes it from the generation before, through that generation's ISMs, once every
// ISM (all generations, one splat) exists. flux.w keeps the point's index for its albedo.
#include "common.glsl"

layout(local_size_x = 64) in;

layout(std430, binding = 0) buffer VplLights { Vpl vplLights[]; };
layout(std430, binding = 2) readonly buffer PointPositions { vec4 pointPositions[]; };
layout(std430, binding = 3) readonly buffer PointNormals { vec4 pointNormals[]; };

uniform int uVplCount;    // per generation
uniform int uTotalVpls;   // every generation
uniform int uPointCount;
uniform uint uSeed;

void main() {
    int vpl = int(gl_GlobalInvocationID.x) + uVplCount;
    if (vpl >= uTotalVpls) return;
    int generation = vpl / uVplCount;
    uint offset = hashUint(uint(generation) * 2246822519u ^ hashUint(uSeed)) % uint(uPointCount);
    uint point = (offset + uint(vpl % uVplCount)) % uint(uPointCount);
    Vpl light;
    light.position = vec4(pointPositions[point].xyz, 1.0);
    light.normal = vec4(pointNormals[point].xyz, 0.0);
    light.flux = vec4(0.0, 0.0, 0.0, float(point));
    vplLights[vpl] = light;
}
