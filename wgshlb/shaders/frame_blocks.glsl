// Frame data (the frame group), uploaded once per frame and shared by every material.
// Lighting happens in view space, as in Ds: the camera sits at the origin looking down -Z.
$camera_layout uniform Camera {
    mat4 viewMatrix;        // world -> view
    mat4 projectionMatrix;  // view -> clip, reversed Z
    vec3 viewDir;           // (0, 0, -1): the parallel projection's view vector
    int projectionType;     // 0 perspective, 1 parallel
} camera;

struct Light {
    int type;         // 0 directional, 1 point, 2 spot
    vec4 color;       // RGBA intensity
    vec3 position;    // view space (point, spot)
    vec3 direction;   // view space unit vector the light points to (directional, spot)
    int falloff;      // 0 constant, 1 linear, 2 quadratic
    float range;      // 0: infinite; no light beyond it otherwise
    float angle;      // spot cone aperture in degrees
};

$lights_layout uniform Lights {
    vec4 ambient;
    int count;        // lights that are on; only those are sent
    Light props[$max_lights];
} lights;
