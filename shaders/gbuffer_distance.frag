// The distance view (gbuffer.depth): the G-buffer normal's w, the distance to the eye in metres.
uniform sampler2D gbufferNormal;

out vec4 outDepth;

void main() {
    outDepth = vec4(texelFetch(gbufferNormal, ivec2(gl_FragCoord.xy), 0).w, 0.0, 0.0, 1.0);
}
