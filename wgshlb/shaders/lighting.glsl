// Lighting helpers with Ds's conventions, for the method code to call.

// The view vector V at a view-space point P: from the eye towards P; in the ray tracer,
// the direction of the ray whose hit is shaded, a reflected ray's at a bounce.
vec3 viewVector(vec3 P) {
    return $view_vector;
}

// The unit surface normal facing the viewer (Ds lights both sides: a normal pointing
// away from the eye is flipped). A zero normal, from a degenerate triangle, faces the eye.
vec3 shadingNormal(vec3 V) {
    float len = length(gNormal);
    vec3 N = len > 0.0 ? gNormal / len : -V;
    return dot(N, V) > 0.0 ? -N : N;
}

// The unit vector L from P towards light i and the distance d to it (0 for a directional
// light). False when the light cannot reach P: out of range, outside a spot's cone, P at
// the light itself, or (in the ray tracer) an occluder in between: the shadow ray.
bool lightVector(int i, vec3 P, out vec3 L, out float d) {
    Light light = lights.props[i];
    d = 0.0;
    if (light.type == 0) {
        L = -light.direction;
        return $light_reaches;
    }
    L = light.position - P;
    d = length(L);
    if (d == 0.0 || (light.range > 0.0 && d > light.range)) {
        return false;
    }
    L /= d;
    if (light.type == 2) {
        // Lit inside the cone: the angle between the spot direction and -L is at most
        // half the aperture (Ds meant this; its code converts to radians twice).
        float halfAngle = radians(clamp(light.angle, 1.0, 179.0)) * 0.5;
        return dot(light.direction, -L) >= cos(halfAngle) && $light_reaches;
    }
    return $light_reaches;
}

// The color of light i arriving at distance d, with its falloff.
vec4 lightColor(int i, float d) {
    Light light = lights.props[i];
    if (light.type == 0 || light.falloff == 0) {
        return light.color;
    }
    float f;
    if (light.range == 0.0) {
        f = light.falloff == 1 ? 1.0 / d : 1.0 / (d * d);
    } else {
        f = 1.0 - d / light.range;
        f = light.falloff == 1 ? f : f * f;
    }
    return light.color * f;
}
