#version 450
// The ray tracer's first kernel: each invocation traces one ray and writes where it hit
// (or that it did not) to `hits`, and a miss's color. The camera's rays are made here;
// each bounce's reflected ones come from the CPU.
//@include frame_blocks.glsl
//@include trace_scene.glsl

layout(local_size_x = $trace_workgroup) in;
void main() {
    uint index = gl_GlobalInvocationID.x;
    if (index >= counts.x) {
        return;
    }
    Ray ray = wgshlb_ray(index);
    vec3 tuv;
    uint instance;
    uint triangle;
    bool hit = ray.directionMax.w > ray.originMin.w && wgshlb_traceScene(
        ray.originMin.xyz, ray.directionMax.xyz, ray.originMin.w, ray.directionMax.w, false,
        tuv, instance, triangle);
    // w: the material slot of what it hit, by which the CPU sorts the hits to shade.
    hits[index] = Hit(vec4(tuv, 0.0), uvec4(instance, triangle, hit ? 1u : 0u,
                                            hit ? instances[instance].info.y : 0u));
    if (!hit) {
        colors[index] = background;  // a hit's color comes from its material's kernel
    }
}
