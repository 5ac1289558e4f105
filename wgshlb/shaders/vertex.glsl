#version 450
//@include frame_blocks.glsl

// Per-actor data (the actors group): one record per actor, indexed by instance. The
// model-view matrix is composed on the CPU in float64, which keeps huge and tiny scenes
// precise.
struct Actor {
    mat4 modelViewMatrix;
    mat4 normalMatrix;  // inverse transpose of the model-view matrix (Ds)
    uint materialIndex;  // its material's record in the draw's array (batched materials)
};

$actors_layout readonly buffer Actors {
    Actor actors[];
};

$vertex_inputs

$varyings_out

$instance_declarations

void main() {
    Actor actor = actors[$instance_index];
    vec4 P = actor.modelViewMatrix * vec4(vertexPosition, 1.0);
    gPosition = P.xyz;
    gNormal = mat3(actor.normalMatrix) * vertexNormal;
    gColor = vertexColor;
    gTexCoord = vertexTexCoord;
    wgshlb_materialIndex = actor.materialIndex;
    gl_Position = camera.projectionMatrix * P;
}
