// The exact distance of the surface point to the VPL, over the scene diagonal (the ISMs' depth unit).
in vec3 vPosition;
flat in vec3 vVplPosition;
uniform float uDepthScale;
out float outDepth;

void main() {
    float depth = length(vPosition - vVplPosition) * uDepthScale;
    outDepth = depth;
    gl_FragDepth = clamp(depth, 0.0, 1.0);
}
