// The frame's lights as uniform arrays (renderer/lights/: each light's record()) and their shadow-map
// / RSM tiles (views). Conventions of ism-method.md and Mitsuba 3's emitters of the same names:
//   spot:        radiant intensity I (W/sr) on the axis, falloff linear in the angle from 1 at the
//                beam angle to 0 at the cutoff; one perspective view.
//   point:       I (W/sr) in every direction; six 90-degree views, the cube faces +x -x +y -y +z -z.
//   directional: irradiance E (W/m^2) across uLightAxis (the direction it travels); one orthographic
//                view.
uniform int uLightCount;
uniform int uLightType[MAX_LIGHTS];
uniform vec3 uLightPosition[MAX_LIGHTS];
uniform vec3 uLightAxis[MAX_LIGHTS];       // spot: unit axis; directional: unit travel direction
uniform vec3 uLightIntensity[MAX_LIGHTS];  // W/sr (spot, point) or W/m^2 (directional), RGB
uniform float uLightCutoff[MAX_LIGHTS];    // radians
uniform float uLightBeam[MAX_LIGHTS];      // radians
uniform int uLightFirstView[MAX_LIGHTS];

float spotFalloff(int light, float theta) {
    if (theta <= uLightBeam[light]) return 1.0;
    if (theta >= uLightCutoff[light]) return 0.0;
    return (uLightCutoff[light] - theta) / (uLightCutoff[light] - uLightBeam[light]);
}

// A light's intensity falloff at angle theta from its view's axis: the spot's cone, none for a point
// light (a directional light's view is orthographic: no angle). The RSM's flux per texel uses it, so
// a light type's emission lives here, not in the passes.
float emissionFalloff(int light, float theta) {
    return uLightType[light] == LIGHT_SPOT ? spotFalloff(light, theta) : 1.0;
}

// The cube face a direction from a point light falls in: the major axis and its sign.
int cubeFace(vec3 d) {
    vec3 a = abs(d);
    if (a.x >= a.y && a.x >= a.z) return d.x > 0.0 ? 0 : 1;
    if (a.y >= a.z) return d.y > 0.0 ? 2 : 3;
    return d.z > 0.0 ? 4 : 5;
}

// Unit direction from x toward the light, the squared distance (1 for a directional light) and the
// falloff times the intensity: E = lightTowards(...) * cos / r2.
vec3 lightToward(int light, vec3 x, out vec3 w, out float r2) {
    int type = uLightType[light];
    if (type == LIGHT_DIRECTIONAL) {
        w = -uLightAxis[light];
        r2 = 1.0;
        return uLightIntensity[light];
    }
    vec3 toLight = uLightPosition[light] - x;
    r2 = max(dot(toLight, toLight), 1e-20);
    w = toLight * inversesqrt(r2);
    if (type == LIGHT_POINT) return uLightIntensity[light];
    return uLightIntensity[light] * emissionFalloff(light, preciseAcos(dot(-w, uLightAxis[light])));
}

// The tile (view) of the light's shadow map / RSM that sees world point x.
int lightViewOf(int light, vec3 x) {
    int view = uLightFirstView[light];
    if (uLightType[light] == LIGHT_POINT) view += cubeFace(x - uLightPosition[light]);
    return view;
}
