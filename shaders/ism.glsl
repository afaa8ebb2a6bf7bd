// Paraboloid imperfect shadow maps (Brabec et al. 2002, Ritschel et al. 2008) in one atlas.
// The same functions serve the splat (ism_splat.comp) and the lookup (indirect.frag), so the two
// can never disagree on the mapping.

// Orthonormal basis around n without a branch on a "not parallel" helper vector
// (Duff et al. 2017, "Building an Orthonormal Basis, Revisited").
void vplBasis(vec3 n, out vec3 t, out vec3 b) {
    float s = n.z >= 0.0 ? 1.0 : -1.0;
    float a = -1.0 / (s + n.z);
    float c = n.x * n.y * a;
    t = vec3(1.0 + s * n.x * n.x * a, s * c, -s * n.x);
    b = vec3(c, s + n.y * n.y * a, -n.y);
}

// Paraboloid coordinates of the unit direction w from a VPL with normal n, whose cosine to n is
// cosToNormal = n . w > 0: the lookup has w and the cosine already, so it skips the normalisation.
vec2 paraboloidUv(vec3 n, vec3 w, float cosToNormal) {
    vec3 t, b;
    vplBasis(n, t, b);
    return vec2(dot(w, t), dot(w, b)) / (1.0 + cosToNormal);
}

// Map world point q into the paraboloid of a VPL at origin with normal n.
// uv in the unit disk, dist = |q - origin|, cosToNormal = l.z. False behind the hemisphere.
bool paraboloidProject(vec3 origin, vec3 n, vec3 q, out vec2 uv, out float dist, out float cosToNormal) {
    vec3 v = q - origin;
    dist = length(v);
    if (dist < 1e-7) return false;
    vec3 w = v / dist;
    cosToNormal = dot(w, n);
    if (cosToNormal <= 0.0) return false;
    uv = paraboloidUv(n, w, cosToNormal);
    return true;
}

ivec2 ismTileOrigin(int vpl, int tilesPerRow, int tileSize) {
    return atlasTileOrigin(vpl, tilesPerRow, tileSize);  // common.glsl
}

ivec2 ismTexelInTile(vec2 uv, int tileSize) {
    return clamp(ivec2(floor((uv * 0.5 + 0.5) * float(tileSize))), ivec2(0), ivec2(tileSize - 1));
}

// ISM_SLOPE_TEXELS: how many texels of a receiver's own tilted surface the depth test forgives. A
// texel spans the angle 2 (1 + l.z) / S; across it a surface at incidence angle i (to the VPL ray)
// changes its distance by about dist * angle * tan(i), and splats and pull-push spread depths over
// a few texels, so the bias grows with that.
#ifndef ISM_SLOPE_TEXELS
#define ISM_SLOPE_TEXELS 3.0
#endif
// A texel a large triangle was drawn into exactly (ismDepthExact) holds the depth at its centre's ray:
// a receiver on that triangle is within half a texel's diagonal of it, so one texel is enough, and a
// receiver just behind the wall is no longer forgiven three.
// (The method's setting, renderer/methods/catalog.py; without one, the flag changes nothing: the exact
// maps of method ir are rasterised, their lowest bits mean nothing.)
#ifndef ISM_EXACT_SLOPE_TEXELS
#define ISM_EXACT_SLOPE_TEXELS ISM_SLOPE_TEXELS
#endif

// The ISM depth test: 1 where the point at `dist` along uv is not behind the stored occluder.
// cosToNormal is l.z at the VPL, cosReceiver the cosine at the receiver. A tile that stayed empty
// after pull-push (-1) occludes nothing.
float ismDepthTest(sampler2D atlas, int vpl, vec2 uv, float dist, float cosToNormal, float cosReceiver,
                   int tileSize, int tilesPerRow, float depthScale, float depthBias) {
    ivec2 texel = ismTileOrigin(vpl, tilesPerRow, tileSize) + ismTexelInTile(uv, tileSize);
    float occluder = texelFetch(atlas, texel, 0).r;
    float texelAngle = 2.0 * (1.0 + cosToNormal) / float(tileSize);
    float c = max(cosReceiver, 0.1);
    float slope = sqrt(1.0 - c * c) / c;
    float texels = ismDepthExact(occluder) ? ISM_EXACT_SLOPE_TEXELS : ISM_SLOPE_TEXELS;
    float bias = depthBias + texels * dist * depthScale * texelAngle * slope;
    return (occluder < 0.0 || dist * depthScale <= occluder + bias) ? 1.0 : 0.0;
}
