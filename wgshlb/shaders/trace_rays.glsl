#version 450
// The ray tracer's first kernel: each invocation traces one ray of `rays` and writes
// where it hit (or that it did not) to `hits`. Rays come from the CPU: the camera's
// primary rays, then each bounce's reflected ones.
//@include frame_blocks.glsl
//@include trace_scene.glsl

layout(local_size_x = $trace_workgroup) in;
void main() {
    uint index = gl_GlobalInvocationID.x;
    if (index >= counts.x) {
        return;
    }
    Ray ray = rays[index];
    vec3 tuv;
    uint instance;
    uint triangle;
    bool hit = ray.directionMax.w > ray.originMin.w && wgshlb_traceScene(
        ray.originMin.xyz, ray.directionMax.xyz, ray.originMin.w, ray.directionMax.w, false,
        tuv, instance, triangle);
    hits[index] = Hit(vec4(tuv, 0.0), uvec4(instance, triangle, hit ? 1u : 0u, 0u));
}
