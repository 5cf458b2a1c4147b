// Ray casts against the BVH built by app/bvh.py (build_bvh, Bvh.node_buffer/triangle_buffer).
//
// Nodes, 32 bytes = 2 vec4 each, node 0 is the root:
//   [min.xyz, a] [max.xyz, b]            a, b: int bits (floatBitsToInt)
//   leaf:     a = first triangle slot, b = triangle count (> 0)
//   interior: a = left child, right child = a + 1, b = 0
// Triangles, 48 bytes = 3 vec4 per slot: [v0.xyz, material bits] [v1 - v0, 0] [v2 - v0, 0].
// A slot is the BVH's triangle order; Bvh.order maps it to the original triangle.
//
// BVH_NODES_BINDING, BVH_TRIANGLES_BINDING, BVH_MAX_DEPTH and BVH_DET_EPSILON come from
// app/shared.py (the builder in app/bvh.py reads the same values).
// The builder keeps every leaf within BVH_MAX_DEPTH of the root, and a push happens at
// most once per level of the current path, so the stack never holds more.
#define BVH_STACK_SIZE BVH_MAX_DEPTH

// The buffers are read through dvec4 views (bit patterns only, no double arithmetic):
// llvmpipe runs every SSBO load with a per-invocation index as a scalar loop over the SIMD
// lanes, at a cost per load that hardly depends on its width, and loads dominate traversal.
// A dvec4 fetches a whole node, and a triangle takes two loads instead of three.
layout(std430, binding = BVH_NODES_BINDING) readonly buffer BvhNodes { dvec4 bvh_nodes[]; };
layout(std430, binding = BVH_TRIANGLES_BINDING) readonly buffer BvhTriangles {
    vec4 bvh_triangles[];
};
layout(std430, binding = BVH_TRIANGLES_BINDING) readonly buffer BvhTrianglePairs {
    dvec4 bvh_triangle_pairs[];  // the same bytes, 32 at a time
};

vec2 bvh_floats(double bits) { return uintBitsToFloat(unpackDouble2x32(bits)); }

struct BvhNode { vec3 lo; vec3 hi; ivec2 links; };  // links = (a, b) of the layout above

BvhNode bvh_node(int index) {
    dvec4 d = bvh_nodes[index];
    uvec2 lo_zw = unpackDouble2x32(d.y), hi_zw = unpackDouble2x32(d.w);
    return BvhNode(vec3(bvh_floats(d.x), uintBitsToFloat(lo_zw.x)),
                   vec3(bvh_floats(d.z), uintBitsToFloat(hi_zw.x)), ivec2(lo_zw.y, hi_zw.y));
}

// A slot's 48 bytes start 32-byte aligned for even slots and 16 bytes later for odd ones:
// one dvec4 load covers the aligned 32 bytes, one vec4 load the other 16.
void bvh_triangle_edges(int slot, out vec3 v0, out vec3 e1, out vec3 e2) {
    bool odd = (slot & 1) != 0;
    dvec4 pair = bvh_triangle_pairs[(3 * slot + int(odd)) >> 1];
    vec3 single = bvh_triangles[odd ? 3 * slot : 3 * slot + 2].xyz;
    vec3 first = vec3(bvh_floats(pair.x), bvh_floats(pair.y).x);
    vec3 second = vec3(bvh_floats(pair.z), bvh_floats(pair.w).x);
    v0 = odd ? single : first;
    e1 = odd ? first : second;
    e2 = odd ? second : single;
}

struct Hit { float t; int triangle; vec2 barycentric; };  // triangle = BVH slot

// Alpha-masked triangles (glTF alphaMode MASK): an includer that defines BVH_ALPHA_MASK
// gives bvh_alpha_cut(slot, barycentric), true where the hit falls in a hole; both
// traversals then pass through it.
#ifdef BVH_ALPHA_MASK
bool bvh_alpha_cut(int slot, vec2 barycentric);
#define BVH_HOLE(slot, uv) bvh_alpha_cut(slot, uv)
#else
#define BVH_HOLE(slot, uv) false
#endif

const float BVH_MISS = 1e38;           // box entry distance of a box that is missed
// Box exits are widened by 2 * gamma(3) (Ize 2013), so float rounding in the slab test
// never culls a box that a triangle hit lies in.
const float BVH_EXIT_SCALE = 1.0000004;

// 1 / dir with near-zero components replaced by a tiny signed value: the slab test then sees
// a huge finite slope instead of 0 * inf = NaN when the origin lies on a slab plane.
vec3 bvh_inverse_direction(vec3 dir) {
    vec3 tiny = mix(vec3(-1e-20), vec3(1e-20), greaterThanEqual(dir, vec3(0.0)));
    return 1.0 / mix(dir, tiny, lessThan(abs(dir), vec3(1e-20)));
}

// Entry distance of the ray into a node's box clipped to [0, t_max], or BVH_MISS.
// (lo - origin) * inv_dir rather than a multiply-add with origin * inv_dir: the latter cancels
// catastrophically for boxes near a far-from-zero origin, which the exit widening can't absorb.
float bvh_box_entry(BvhNode node, vec3 origin, vec3 inv_dir, float t_max) {
    vec3 t0 = (node.lo - origin) * inv_dir;
    vec3 t1 = (node.hi - origin) * inv_dir;
    vec3 near = min(t0, t1), far = max(t0, t1);
    float enter = max(max(near.x, near.y), max(near.z, 0.0));
    float exit = min(min(far.x, far.y), min(far.z, t_max)) * BVH_EXIT_SCALE;
    return enter <= exit ? enter : BVH_MISS;
}

// Two-sided Möller–Trumbore: true with t and (u, v) for a hit with 0 < t < t_max.
bool bvh_hit_triangle(int slot, vec3 origin, vec3 dir, float t_max, out float t, out vec2 uv) {
    vec3 v0, e1, e2;
    bvh_triangle_edges(slot, v0, e1, e2);
    vec3 p = cross(dir, e2);
    float det = dot(e1, p);
    // Parallel rays and degenerate triangles; also keeps 1/det finite, so no NaN below.
    if (abs(det) <= BVH_DET_EPSILON) return false;
    float inv_det = 1.0 / det;
    vec3 s = origin - v0;
    vec3 q = cross(s, e1);
    uv = vec2(dot(s, p), dot(dir, q)) * inv_det;
    t = dot(e2, q) * inv_det;
    return uv.x >= 0.0 && uv.y >= 0.0 && uv.x + uv.y <= 1.0 && t > 0.0 && t < t_max;
}

const ivec2 BVH_DONE = ivec2(0, -1);  // links of "no node left"

// One interior step: links becomes the child that the ray enters first (before t_max); the
// other one comes back in far / far_enter, BVH_MISS if it is not entered. False when
// neither child is entered.
bool bvh_enter_children(inout ivec2 links, vec3 origin, vec3 inv_dir, float t_max,
                        out ivec2 far, out float far_enter) {
    BvhNode left = bvh_node(links.x), right = bvh_node(links.x + 1);
    float l_enter = bvh_box_entry(left, origin, inv_dir, t_max);
    float r_enter = bvh_box_entry(right, origin, inv_dir, t_max);
    bool left_first = l_enter <= r_enter;
    links = left_first ? left.links : right.links;
    far = left_first ? right.links : left.links;
    far_enter = max(l_enter, r_enter);
    return min(l_enter, r_enter) != BVH_MISS;
}

// Both traversals run one flat loop whose every iteration may expand one interior node AND
// test one triangle of the leaf reached last: llvmpipe executes all branches of a loop body
// for its SIMD lanes anyway, so a nested per-leaf loop would only add iterations.
bool trace_closest(vec3 origin, vec3 dir, float t_max, out Hit hit) {
    hit = Hit(t_max, -1, vec2(0.0));
    vec3 inv_dir = bvh_inverse_direction(dir);
    BvhNode root = bvh_node(0);
    ivec2 links = bvh_box_entry(root, origin, inv_dir, t_max) == BVH_MISS ? BVH_DONE : root.links;
    // Far children's links and entry distances: a pop skips boxes that start beyond the
    // closest hit found since the push.
    ivec2 stack_links[BVH_STACK_SIZE];
    float stack_enter[BVH_STACK_SIZE];
    int sp = 0;
    int slot = 0, slot_end = 0;  // triangles of the current leaf still to test
    while (links.y >= 0 || slot < slot_end) {
        bool pop = false;
        if (links.y > 0) {
            if (slot == slot_end) {  // else the leaf waits for the previous one
                slot = links.x;
                slot_end = links.x + links.y;
                pop = true;
            }
        } else if (links.y == 0) {
            ivec2 far;
            float far_enter;
            pop = !bvh_enter_children(links, origin, inv_dir, hit.t, far, far_enter);
            if (far_enter != BVH_MISS) {
                stack_links[sp] = far;
                stack_enter[sp] = far_enter;
                ++sp;
            }
        }
        if (slot < slot_end) {
            float t;
            vec2 uv;
            if (bvh_hit_triangle(slot, origin, dir, hit.t, t, uv) && !BVH_HOLE(slot, uv)) {
                hit = Hit(t, slot, uv);
            }
            ++slot;
        }
        if (pop) {
            links = BVH_DONE;
            while (sp > 0) {
                --sp;
                if (stack_enter[sp] < hit.t) {
                    links = stack_links[sp];
                    break;
                }
            }
        }
    }
    return hit.triangle >= 0;
}

// Shadow rays: the same loop, returning at the first hit. Nearer children first finds
// occluders sooner here too.
bool trace_any(vec3 origin, vec3 dir, float t_max) {
    vec3 inv_dir = bvh_inverse_direction(dir);
    BvhNode root = bvh_node(0);
    ivec2 links = bvh_box_entry(root, origin, inv_dir, t_max) == BVH_MISS ? BVH_DONE : root.links;
    ivec2 stack_links[BVH_STACK_SIZE];
    int sp = 0;
    int slot = 0, slot_end = 0;
    while (links.y >= 0 || slot < slot_end) {
        bool pop = false;
        if (links.y > 0) {
            if (slot == slot_end) {
                slot = links.x;
                slot_end = links.x + links.y;
                pop = true;
            }
        } else if (links.y == 0) {
            ivec2 far;
            float far_enter;
            pop = !bvh_enter_children(links, origin, inv_dir, t_max, far, far_enter);
            if (far_enter != BVH_MISS) stack_links[sp++] = far;
        }
        if (slot < slot_end) {
            float t;
            vec2 uv;
            if (bvh_hit_triangle(slot, origin, dir, t_max, t, uv) && !BVH_HOLE(slot, uv)) {
                return true;
            }
            ++slot;
        }
        if (pop) links = sp > 0 ? stack_links[--sp] : BVH_DONE;
    }
    return false;
}

int triangle_material(int triangle) { return floatBitsToInt(bvh_triangles[3 * triangle].w); }

// Unit geometric normal, cross(e1, e2) normalised; a zero-area triangle gives +y, not NaN.
vec3 triangle_normal(int triangle) {
    vec3 n = cross(bvh_triangles[3 * triangle + 1].xyz, bvh_triangles[3 * triangle + 2].xyz);
    // Divided by its largest component first, so that dot(n, n) of a tiny triangle (edges
    // around 1e-10 and less) does not underflow to 0.
    float largest = max(max(abs(n.x), abs(n.y)), abs(n.z));
    return largest > 0.0 ? normalize(n / largest) : vec3(0.0, 1.0, 0.0);
}
