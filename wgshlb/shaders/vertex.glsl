#version 450
//@include frame_blocks.glsl

// Per-actor data (group 2): one record per actor, indexed by instance. The model-view
// matrix is composed on the CPU in float64, which keeps huge and tiny scenes precise.
struct Actor {
    mat4 modelViewMatrix;
    mat4 normalMatrix;  // inverse transpose of the model-view matrix (Ds)
};

layout(set = 2, binding = 0) readonly buffer Actors {
    Actor actors[];
};

layout(location = 0) in vec3 vertexPosition;
layout(location = 1) in vec3 vertexNormal;
layout(location = 2) in vec4 vertexColor;

layout(location = 0) out vec3 gPosition;
layout(location = 1) out vec3 gNormal;
layout(location = 2) out vec4 gColor;

void main() {
    Actor actor = actors[gl_InstanceIndex];
    vec4 P = actor.modelViewMatrix * vec4(vertexPosition, 1.0);
    gPosition = P.xyz;
    gNormal = mat3(actor.normalMatrix) * vertexNormal;
    gColor = vertexColor;
    gl_Position = camera.projectionMatrix * P;
}
