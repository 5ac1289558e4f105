#version 450
//@include frame_blocks.glsl
//@insert material
//@insert textures
//@include fragment_inputs.glsl
//@include lighting.glsl
//@insert methods
void main() {
//@insert load_material
    fragColor = MainShader();
}
