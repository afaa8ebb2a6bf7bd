in vec3 vColor;
out vec4 outColor;
void main() {
    // Normalised flux colour, brightened so dim VPLs still show.
    outColor = vec4(0.25 + 0.75 * vColor / max(max(vColor.r, max(vColor.g, vColor.b)), 1e-30), 1.0);
}
