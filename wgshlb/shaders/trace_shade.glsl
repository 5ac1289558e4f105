#version 450
// The ray tracer's shading kernel for one shader's materials: each invocation takes one
// hit on an actor of the material this dispatch shades, sets the fragment inputs from
// it (as private globals: a compute shader has no stage inputs) and writes
// MainShader()'s color. lightVector casts shadow rays here.
//@include frame_blocks.glsl
//@insert material
//@insert textures
//@include trace_scene.glsl

$dispatch_layout uniform Dispatch {
    uvec4 dispatch;  // x: the material's slot, y: its first entry in `shaded`, z: their count
};
// The rays whose hits are this pass's, sorted by material slot: this dispatch shades
// shaded[dispatch.y .. dispatch.y + dispatch.z - 1].
$shaded_layout readonly buffer Shaded {
    uint shaded[];
};

// The fragment inputs, set from the hit. gPosition and gTexCoord are held at four
// points: the hit (0) and, for derivatives, its quad's top-left pixel (1), the pixel
// right of that (2) and the one below it (3); method code reads the one `wgshlb_at` picks.
vec3 gNormal;
vec4 gColor;
int wgshlb_at;
vec3 wgshlb_positions[4];
vec2 wgshlb_texcoords[4];
#define gPosition wgshlb_positions[wgshlb_at]
#define gTexCoord wgshlb_texcoords[wgshlb_at]
// The hit's geometric normal (view space, unit): shadow rays start off the surface.
vec3 wgshlb_faceNormal;
// The shaded ray's unit direction, towards the hit: viewVector's V (and so the side
// shadingNormal faces), the camera's for a camera ray, the mirror's for a reflected one.
vec3 wgshlb_incoming;
vec4 wgshlb_sampled;

// Implicit-LOD sampling is refused in compute. A fragment shader's level of detail
// comes from the coordinate's differences across its pixel quad: here the coordinate
// expression is evaluated at the quad's points (1, 2, 3) for textureGrad, then at the
// hit (0), which method code goes on reading.
#define texture(S, UV) (wgshlb_sampled = textureGrad(S, (wgshlb_at = 0, UV), (wgshlb_at = 2, UV) - (wgshlb_at = 1, UV), (wgshlb_at = 3, UV) - (wgshlb_at = 1, UV)), wgshlb_at = 0, wgshlb_sampled)

// The barycentric weights of the view-space point q, on the plane of triangle (a, b, c).
vec3 wgshlb_weights(vec3 q, vec3 a, vec3 b, vec3 c) {
    vec3 e1 = b - a;
    vec3 e2 = c - a;
    vec3 r = q - a;
    float d11 = dot(e1, e1);
    float d12 = dot(e1, e2);
    float d22 = dot(e2, e2);
    float denominator = d11 * d22 - d12 * d12;
    if (denominator == 0.0) {
        return vec3(1.0, 0.0, 0.0);
    }
    float u = (d22 * dot(r, e1) - d12 * dot(r, e2)) / denominator;
    float v = (d11 * dot(r, e2) - d12 * dot(r, e1)) / denominator;
    return vec3(1.0 - u - v, u, v);
}

// Where the camera ray of the pixel `offset` pixels from this ray's meets the plane
// through `a` with normal n.
vec3 wgshlb_quadPoint(Ray ray, vec2 offset, vec3 a, vec3 n) {
    vec3 shift = vec3(offset * pixel.xy, 0.0);
    bool perspective = camera.projectionType == 0;
    vec3 origin = ray.originMin.xyz + (perspective ? vec3(0.0) : shift);
    vec3 direction = ray.directionMax.xyz + (perspective ? shift : vec3(0.0));
    float along = dot(direction, n);
    return origin + (along != 0.0 ? dot(a - origin, n) / along : 0.0) * direction;
}

// Whether nothing lies between P and the light, d away along L (0: infinitely far).
bool wgshlb_unshadowed(vec3 P, vec3 L, float d) {
    if (counts.z == 0u) {
        return true;
    }
    // Off the surface on the light's side, by a step relative to the point's distance.
    float step = 1e-4 * max(1.0, length(P));
    vec3 origin = P + (dot(wgshlb_faceNormal, L) >= 0.0 ? step : -step) * wgshlb_faceNormal;
    float far = d > 0.0 ? d - step : 3.4e38;
    vec3 tuv;
    uint instance;
    uint triangle;
    return !wgshlb_traceScene(origin, L, 0.0, far, true, tuv, instance, triangle);
}

//@include lighting.glsl
//@insert methods
layout(local_size_x = $trace_workgroup) in;
void main() {
    if (gl_GlobalInvocationID.x >= dispatch.z) {
        return;
    }
    uint index = shaded[dispatch.y + gl_GlobalInvocationID.x];
    Hit hit = hits[index];
    Instance instance = instances[hit.ids.x];
    Triangle triangle = triangles[hit.ids.y];
    uvec3 corners = floatBitsToUint(vec3(triangle.a.w, triangle.b.w, triangle.c.w));
    vec4 a = vertices[2u * corners.x];
    vec4 b = vertices[2u * corners.y];
    vec4 c = vertices[2u * corners.z];
    vec4 na = vertices[2u * corners.x + 1u];
    vec4 nb = vertices[2u * corners.y + 1u];
    vec4 nc = vertices[2u * corners.z + 1u];
    wgshlb_at = 0;
    vec3 va = (instance.modelView * vec4(a.xyz, 1.0)).xyz;
    vec3 vb = (instance.modelView * vec4(b.xyz, 1.0)).xyz;
    vec3 vc = (instance.modelView * vec4(c.xyz, 1.0)).xyz;
    float u = hit.tuv.y;
    float v = hit.tuv.z;
    vec3 weights = vec3(1.0 - u - v, u, v);
    mat3x2 uvs = mat3x2(vec2(a.w, na.w), vec2(b.w, nb.w), vec2(c.w, nc.w));
    wgshlb_positions[0] = mat3(va, vb, vc) * weights;
    wgshlb_texcoords[0] = uvs * weights;
    gNormal = mat3(instance.normalMatrix) * (mat3(na.xyz, nb.xyz, nc.xyz) * weights);
    gColor = vec4(1.0);
    vec3 plane = cross(vb - va, vc - va);
    wgshlb_faceNormal = length(plane) > 0.0 ? normalize(plane) : vec3(0.0, 0.0, 1.0);
    Ray ray = wgshlb_ray(index);
    wgshlb_incoming = normalize(ray.directionMax.xyz);
    if (ray.cone.z != 0.0) {
        // A camera ray: its quad's rays met on the triangle's plane (cone.z - 1 and cone.w:
        // the pixel's column and row in its quad; the rasterizer's derivatives are coarse,
        // across the quad's top row and down its left column).
        vec2 corner = -vec2(ray.cone.z - 1.0, ray.cone.w);
        for (int k = 1; k < 4; ++k) {
            vec2 offset = corner + vec2(k == 2 ? 1.0 : 0.0, k == 3 ? 1.0 : 0.0);
            vec3 q = wgshlb_quadPoint(ray, offset, va, plane);
            wgshlb_positions[k] = q;
            wgshlb_texcoords[k] = uvs * wgshlb_weights(q, va, vb, vc);
        }
    } else {
        // A reflected ray: its cone's width at the hit (cone.x at its origin, growing by
        // cone.y per unit of t), over the surface at this slant, in texture units.
        vec2 ta = uvs[1] - uvs[0];
        vec2 tb = uvs[2] - uvs[0];
        float area = length(plane);
        float textureArea = abs(ta.x * tb.y - ta.y * tb.x);
        float facing = max(abs(dot(wgshlb_faceNormal, normalize(ray.directionMax.xyz))), 1e-3);
        float width = (ray.cone.x + ray.cone.y * hit.tuv.x) / facing;
        float footprint = area > 0.0 ? width * sqrt(textureArea / area) : 0.0;
        for (int k = 1; k < 4; ++k) {
            wgshlb_positions[k] = wgshlb_positions[0];
            wgshlb_texcoords[k] = wgshlb_texcoords[0]
                + vec2(k == 2 ? footprint : 0.0, k == 3 ? footprint : 0.0);
        }
    }
//@insert load_material
    colors[index] = MainShader();
}
