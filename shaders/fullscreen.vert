// One triangle that covers the viewport; vUV in [0,1]^2 with v = 0 at the bottom row.
out vec2 vUV;
void main() {
    vec2 corner = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2);
    vUV = corner;
    gl_Position = vec4(corner * 2.0 - 1.0, 0.0, 1.0);
}
