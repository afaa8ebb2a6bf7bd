// World-space geometry seen through one view-projection (camera or light).
layout(location = 0) in vec3 inPosition;
layout(location = 1) in vec3 inNormal;
layout(location = 2) in vec2 inUV;

uniform mat4 uViewProjection;

out vec3 vPosition;
out vec3 vNormal;
out vec2 vUV;

void main() {
    vPosition = inPosition;
    vNormal = inNormal;
    vUV = inUV;
    gl_Position = uViewProjection * vec4(inPosition, 1.0);
}
