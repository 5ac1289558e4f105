// The ray tracer's scene (the trace group), shared by its kernels: a two-level BVH in
// view space. The top level's leaves are instances (actors), each with its mesh's bottom
// level in object space; all nodes share one array. A node is two vec4: its box, and in
// the w components (as uint bits) `first` and `count`: a leaf's primitives are
// first .. first + count - 1, an inner node's children first and first + 1 (scene/bvh.py).
struct BvhNode {
    vec4 lowerFirst;
    vec4 upperCount;
};
$nodes_layout readonly buffer Nodes {
    BvhNode nodes[];
};
// Triangles in leaf order: their corners' positions (object space), read in place by
// the traversal, with in w (as uint bits) each corner's index into `vertices`.
struct Triangle {
    vec4 a;
    vec4 b;
    vec4 c;
};
$triangles_layout readonly buffer Triangles {
    Triangle triangles[];
};
// Two vec4 a vertex: (position, u), (normal, v), object space.
$vertices_layout readonly buffer Vertices {
    vec4 vertices[];
};
struct Instance {
    mat4 viewToObject;   // the inverse of modelView
    mat4 modelView;      // object -> view
    mat4 normalMatrix;   // inverse transpose of modelView (Ds)
    uvec4 info;          // x: its bottom level's root node, y: its material's slot
};
$instances_layout readonly buffer Instances {
    Instance instances[];
};
// A ray in view space: origin and tmin, direction and tmax, its cone (width at the
// origin, spread angle per unit length) for texture level of detail.
struct Ray {
    vec4 originMin;
    vec4 directionMax;
    vec4 cone;
};
$rays_layout readonly buffer Rays {
    Ray rays[];
};
// Where ray i hit: t and barycentrics (u, v); the instance, the triangle, 1 if it hit,
// and the material slot of the instance.
struct Hit {
    vec4 tuv;
    uvec4 ids;
};
$hits_layout buffer Hits {
    Hit hits[];
};
$colors_layout buffer Colors {
    vec4 colors[];
};
$trace_layout uniform Trace {
    // x: rays, y: the top level's root node, z: shadows on (1) or off (0), w: 1 where the
    // rays are the camera's, made here (wgshlb_ray), 0 where `rays` holds them.
    uvec4 counts;
    uvec4 image;  // x, y: the image's width and height, z: rays a pixel
    // xy: one pixel across and down (y grows downwards) in view space, of a camera ray's
    // direction in perspective, of its origin in a parallel projection.
    vec4 pixel;
    vec4 lens;  // x, y: the near and far planes; z, w: 1 / projection[0][0], 1 / [1][1]
    vec4 background;  // what a ray that hits nothing sees
    vec4 samples[4];  // xy: each of a pixel's rays' offset from its centre, in pixels
};

// Ray `index`: one the CPU sent (a bounce's), or the camera's, made as camera_rays in
// render/raytracer.py makes them: index = (row * width + column) * rays a pixel + sample.
Ray wgshlb_ray(uint index) {
    if (counts.w == 0u) {
        return rays[index];
    }
    uint pixelIndex = index / image.z;
    vec2 offset = samples[index % image.z].xy;
    uint x = pixelIndex % image.x;
    uint y = pixelIndex / image.x;
    float sx = ((float(x) + 0.5 + offset.x) / float(image.x) * 2.0 - 1.0) * lens.z;
    float sy = (1.0 - (float(y) + 0.5 + offset.y) / float(image.y) * 2.0) * lens.w;
    vec4 quad = vec4(0.0, 0.0, 1.0 + float(x % 2u), float(y % 2u));
    float pixelAngle = 2.0 * lens.w / float(image.y);
    if (camera.projectionType == 0) {
        return Ray(vec4(0.0, 0.0, 0.0, lens.x), vec4(sx, sy, -1.0, lens.y),
                   quad + vec4(0.0, pixelAngle / sqrt(sx * sx + sy * sy + 1.0), 0.0, 0.0));
    }
    return Ray(vec4(sx, sy, 0.0, lens.x), vec4(0.0, 0.0, -1.0, lens.y),
               quad + vec4(pixelAngle, 0.0, 0.0, 0.0));
}

// The slab test: the entry distance of the ray into the box, or -1 when it misses it
// within [tmin, tmax].
float wgshlb_enterBox(vec3 lower, vec3 upper, vec3 origin, vec3 inverse, float tmin,
                      float tmax) {
    vec3 t0 = (lower - origin) * inverse;
    vec3 t1 = (upper - origin) * inverse;
    vec3 near = min(t0, t1);
    vec3 far = max(t0, t1);
    float enter = max(max(near.x, near.y), max(near.z, tmin));
    float leave = min(min(far.x, far.y), min(far.z, tmax));
    return enter <= leave ? enter : -1.0;
}

// Moller-Trumbore: t and barycentrics of the ray's hit on triangle (a, b, c), if any
// nearer than `tmax` and past `tmin`.
bool wgshlb_hitTriangle(vec3 origin, vec3 direction, vec3 a, vec3 b, vec3 c, float tmin,
                        float tmax, out vec3 tuv) {
    vec3 e1 = b - a;
    vec3 e2 = c - a;
    vec3 p = cross(direction, e2);
    float det = dot(e1, p);
    tuv = vec3(0.0);
    if (abs(det) < 1e-30) {
        return false;
    }
    float inv = 1.0 / det;
    vec3 s = origin - a;
    float u = dot(s, p) * inv;
    vec3 q = cross(s, e1);
    float v = dot(direction, q) * inv;
    float t = dot(e2, q) * inv;
    tuv = vec3(t, u, v);
    return u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > tmin && t < tmax;
}

vec3 wgshlb_inverse(vec3 d) {
    // A zero component would give inf * 0 = NaN in the slab test: nudge it.
    return 1.0 / vec3(abs(d.x) > 1e-30 ? d.x : 1e-30, abs(d.y) > 1e-30 ? d.y : 1e-30,
                      abs(d.z) > 1e-30 ? d.z : 1e-30);
}

// The children of the inner node whose first child is `first` that the ray enters
// before `best`: how many (0, 1 or 2), the nearer one and the farther.
int wgshlb_children(uint first, vec3 origin, vec3 inverse, float tmin, float best,
                    out uint nearer, out uint farther) {
    float left = wgshlb_enterBox(nodes[first].lowerFirst.xyz, nodes[first].upperCount.xyz,
                                 origin, inverse, tmin, best);
    float right = wgshlb_enterBox(nodes[first + 1u].lowerFirst.xyz,
                                  nodes[first + 1u].upperCount.xyz, origin, inverse, tmin,
                                  best);
    bool leftNearer = left >= 0.0 && (right < 0.0 || left <= right);
    nearer = leftNearer ? first : first + 1u;
    farther = leftNearer ? first + 1u : first;
    return (left >= 0.0 ? 1 : 0) + (right >= 0.0 ? 1 : 0);
}

// The traversals' stacks, one a level: globals, not locals, because naga zero-fills a
// local array at every call (a bottom level is entered once per instance a ray meets).
// Not reentrant: the scene's traversal calls the mesh's, nothing else calls either.
uint wgshlb_meshStack[$trace_stack];
uint wgshlb_sceneStack[$trace_stack];

// Nearer-child-first traversal of the bottom level under `root`, in object space.
// `best` holds the nearest t so far (shrinks when a triangle is nearer).
bool wgshlb_traceMesh(uint root, vec3 origin, vec3 direction, float tmin, bool anyHit,
                      inout float best, out uint triangle, out vec2 uv) {
    vec3 inverse = wgshlb_inverse(direction);
    int top = 0;
    bool found = false;
    triangle = 0u;
    uv = vec2(0.0);
    if (wgshlb_enterBox(nodes[root].lowerFirst.xyz, nodes[root].upperCount.xyz, origin,
                        inverse, tmin, best) < 0.0) {
        return false;
    }
    wgshlb_meshStack[top++] = root;
    while (top > 0) {
        BvhNode node = nodes[wgshlb_meshStack[--top]];
        uint first = floatBitsToUint(node.lowerFirst.w);
        uint count = floatBitsToUint(node.upperCount.w);
        if (count > 0u) {
            for (uint i = first; i < first + count; ++i) {
                Triangle corners = triangles[i];
                vec3 tuv;
                if (wgshlb_hitTriangle(origin, direction, corners.a.xyz, corners.b.xyz,
                                       corners.c.xyz, tmin, best, tuv)) {
                    best = tuv.x;
                    triangle = i;
                    uv = tuv.yz;
                    found = true;
                    if (anyHit) {
                        return true;
                    }
                }
            }
            continue;
        }
        uint nearer;
        uint farther;
        int visits = wgshlb_children(first, origin, inverse, tmin, best, nearer, farther);
        // The farther child goes on the stack first, so the nearer is visited first.
        if (visits == 2) {
            wgshlb_meshStack[top++] = farther;
        }
        if (visits > 0) {
            wgshlb_meshStack[top++] = nearer;
        }
    }
    return found;
}

// The nearest hit of a view-space ray, over the top level's instances; with `anyHit`,
// the first found (a shadow ray). t is the same in view and object space: the ray is
// carried over by the affine viewToObject without normalizing its direction.
bool wgshlb_traceScene(vec3 origin, vec3 direction, float tmin, float tmax, bool anyHit,
                       out vec3 tuv, out uint instanceHit, out uint triangleHit) {
    vec3 inverse = wgshlb_inverse(direction);
    int top = 0;
    float best = tmax;
    bool found = false;
    tuv = vec3(0.0);
    instanceHit = 0u;
    triangleHit = 0u;
    uint root = counts.y;
    if (wgshlb_enterBox(nodes[root].lowerFirst.xyz, nodes[root].upperCount.xyz, origin,
                        inverse, tmin, best) < 0.0) {
        return false;
    }
    wgshlb_sceneStack[top++] = root;
    while (top > 0) {
        BvhNode node = nodes[wgshlb_sceneStack[--top]];
        uint first = floatBitsToUint(node.lowerFirst.w);
        uint count = floatBitsToUint(node.upperCount.w);
        if (count > 0u) {
            for (uint i = first; i < first + count; ++i) {
                Instance instance = instances[i];
                vec3 o = (instance.viewToObject * vec4(origin, 1.0)).xyz;
                vec3 d = mat3(instance.viewToObject) * direction;
                uint triangle;
                vec2 uv;
                if (wgshlb_traceMesh(instance.info.x, o, d, tmin, anyHit, best, triangle, uv)) {
                    found = true;
                    instanceHit = i;
                    triangleHit = triangle;
                    tuv = vec3(best, uv);
                    if (anyHit) {
                        return true;
                    }
                }
            }
            continue;
        }
        uint nearer;
        uint farther;
        int visits = wgshlb_children(first, origin, inverse, tmin, best, nearer, farther);
        // The farther child goes on the stack first, so the nearer is visited first.
        if (visits == 2) {
            wgshlb_sceneStack[top++] = farther;
        }
        if (visits > 0) {
            wgshlb_sceneStack[top++] = nearer;
        }
    }
    return found;
}
