// The spot light of ism-method.md: radiant intensity I (W/sr) on the axis, falloff linear in the
// angle from 1 at the beam angle to 0 at the cutoff angle.
uniform vec3 uLightPosition;
uniform vec3 uLightAxis;       // unit vector
uniform vec3 uLightIntensity;  // W/sr, RGB
uniform float uLightCutoff;    // radians
uniform float uLightBeam;      // radians

float spotFalloff(float theta) {
    if (theta <= uLightBeam) return 1.0;
    if (theta >= uLightCutoff) return 0.0;
    return (uLightCutoff - theta) / (uLightCutoff - uLightBeam);
}

// Falloff toward a world point: theta is the angle between the axis and the direction to x.
float spotFalloffToward(vec3 x) {
    vec3 w = normalize(x - uLightPosition);
    return spotFalloff(preciseAcos(dot(w, uLightAxis)));
}
