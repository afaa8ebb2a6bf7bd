// Ceiling of the scene raster passes (renderer/tools/throughput.py): the scene's triangles transformed by
// one matrix into a small target, so the cost is vertex work and triangle setup, not fill.
in vec3 inPosition;
uniform mat4 uViewProjection;
void main() { gl_Position = uViewProjection * vec4(inPosition, 1.0); }
