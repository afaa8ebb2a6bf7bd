// Dimmed albedo behind the VPL dots.
uniform sampler2D gbufferAlbedo;
out vec4 outColor;
void main() { outColor = vec4(0.3 * texelFetch(gbufferAlbedo, ivec2(gl_FragCoord.xy), 0).rgb, 1.0); }
