// The point cloud from its samples and the current triangles: point i lies on triangle t_i at
// barycentrics (1 - b1 - b2, b1, b2), so a moved object's points move with it without resampling.
// The vertex buffer is read as floats: 8 per vertex (position, normal, uv), 3 vertices per triangle.
#include "records.glsl"

layout(local_size_x = POINTS_LOCAL_SIZE) in;

struct PointSample {
    uint triangle;
    float b1;
    float b2;
    float unused;
    vec4 albedo;  // rgb: the surface's albedo at the point
};

layout(std430, binding = 0) readonly buffer Vertices { float vertexData[]; };
layout(std430, binding = 1) readonly buffer Samples { PointSample samples[]; };
layout(std430, binding = 2) writeonly buffer Positions { vec4 positions[]; };
layout(std430, binding = 3) writeonly buffer Normals { vec4 normals[]; };
layout(std430, binding = 4) writeonly buffer Albedos { vec4 albedos[]; };

uniform int uPointCount;

vec3 vertexVector(uint triangle, uint corner, uint offset) {
    uint base = triangle * 24u + corner * 8u + offset;
    return vec3(vertexData[base], vertexData[base + 1u], vertexData[base + 2u]);
}

void main() {
    uint i = gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x;
    if (i >= uint(uPointCount)) return;
    PointSample s = samples[i];
    vec3 b = vec3(1.0 - s.b1 - s.b2, s.b1, s.b2);
    vec3 position = b.x * vertexVector(s.triangle, 0u, 0u) + b.y * vertexVector(s.triangle, 1u, 0u) +
                    b.z * vertexVector(s.triangle, 2u, 0u);
    vec3 normal = b.x * vertexVector(s.triangle, 0u, 3u) + b.y * vertexVector(s.triangle, 1u, 3u) +
                  b.z * vertexVector(s.triangle, 2u, 3u);
    positions[i] = vec4(position, 1.0);
    normals[i] = vec4(normal * inversesqrt(max(dot(normal, normal), 1e-30)), 0.0);
    albedos[i] = s.albedo;
}
