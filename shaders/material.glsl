// Lambertian material: albedo = Kd (or baseColorFactor) times the sRGB-decoded diffuse texture.
uniform vec3 uAlbedo;
uniform sampler2D uAlbedoTexture;  // GL_SRGB8_ALPHA8: sampling returns linear values

// rgb: linear albedo, a: coverage (alpha-tested foliage and chains discard below 0.5)
vec4 surfaceAlbedo(vec2 uv) {
    vec4 texel = texture(uAlbedoTexture, uv);
    return vec4(uAlbedo * texel.rgb, texel.a);
}

// Two-sided shading: turn the normal toward the viewer (camera or light).
vec3 faceToward(vec3 normal, vec3 position, vec3 viewer) {
    vec3 n = normalize(normal);
    return dot(n, viewer - position) < 0.0 ? -n : n;
}
