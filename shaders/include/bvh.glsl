// Ray casts against the BVH built by app/bvh.py (build_bvh, Bvh.node_buffer/triangle_buffer).
//
// Nodes: the 4-wide tree (app/bvh.py collapse_wide), 64 bytes = 16 words each, node 0 is the
// root; children's boxes in 8-bit steps of 2^(E - 127) per axis from the node's origin:
//   [origin.xyz, exponents E.xyz in bytes 0-2] [lo.x, lo.y, lo.z, hi.x] [hi.y, hi.z,
//   link0, link1] [link2, link3, 0, 0]      bounds: byte i = child i's
//   link >= 0: a wide node; BVH_EMPTY: no child; else a leaf, ~(first slot << 4 | count)
// Triangles, 48 bytes = 3 vec4 per slot: [v0.xyz, material bits] [v1 - v0, 0] [v2 - v0, 0].
// A slot is the BVH's triangle order; Bvh.order maps it to the original triangle.
//
// BVH_MAX_DEPTH, BVH_DET_EPSILON and BVH_TEXTURE_WIDTH come from app/shared.py (the builder
// in app/bvh.py reads the same values).
// No wide node is deeper than the binary tree's BVH_MAX_DEPTH; the stack holds the entered
// siblings (at most 3) of each node on the current path, so never more than 3 per level.
#define BVH_STACK_SIZE (3 * BVH_MAX_DEPTH)
#define BVH_EMPTY (-1)
#define BVH_COUNT_BITS 4

// Both arrays are read as rgba32ui textures, BVH_TEXTURE_WIDTH texels a row, 16 bytes a
// texel in the buffers' byte order (app/gpu_scene.py bvh_textures): node i is texels 4i to
// 4i + 3 (never split across rows), slot s texels 3s to 3s + 2. llvmpipe runs an SSBO load
// at a per-invocation index as a scalar loop over the SIMD lanes, at 10x the cost of a
// texelFetch on this machine (docs/bench/llvmpipe_loads.md), and loads dominate
// traversal.
uniform usampler2D u_bvh_nodes;
uniform usampler2D u_bvh_triangles;

uvec4 bvh_texel(usampler2D words, int i) {
    return texelFetch(words, ivec2(i & (BVH_TEXTURE_WIDTH - 1), i / BVH_TEXTURE_WIDTH), 0);
}

vec3 bvh_triangle_vec3(int slot, int part) {
    return uintBitsToFloat(bvh_texel(u_bvh_triangles, 3 * slot + part).xyz);
}

void bvh_triangle_edges(int slot, out vec3 v0, out vec3 e1, out vec3 e2) {
    v0 = bvh_triangle_vec3(slot, 0);
    e1 = bvh_triangle_vec3(slot, 1);
    e2 = bvh_triangle_vec3(slot, 2);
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

vec4 bvh_bytes(uint word) { return vec4((uvec4(word) >> uvec4(0, 8, 16, 24)) & 0xFFu); }

// One axis of the slab test for the four children: their bounds decoded exactly as the
// builder did (origin + q * step, q * step exact), then entry and exit distances.
// (lo - origin) * inv_dir rather than a multiply-add with origin * inv_dir: the latter cancels
// catastrophically for boxes near a far-from-zero origin, which the exit widening can't absorb.
void bvh_slabs(float node_origin, float step, uint lo_bytes, uint hi_bytes, float origin,
               float inv_dir, inout vec4 enter, inout vec4 exit) {
    // precise: the compiler may neither reassociate nor drop the decode's rounding, which
    // must be the builder's (a fused multiply-add would round alike: q * step is exact).
    precise vec4 lo = node_origin + bvh_bytes(lo_bytes) * step;
    precise vec4 hi = node_origin + bvh_bytes(hi_bytes) * step;
    vec4 t0 = (lo - origin) * inv_dir;
    vec4 t1 = (hi - origin) * inv_dir;
    enter = max(enter, min(t0, t1));
    exit = min(exit, max(t0, t1));
}

// Node `index`'s children: their links, and the ray's entry distances into their boxes
// clipped to [0, t_max], BVH_MISS for a box missed or no child.
void bvh_children(int index, vec3 origin, vec3 inv_dir, float t_max, out vec4 enter,
                  out ivec4 links) {
    uvec4 a = bvh_texel(u_bvh_nodes, 4 * index), b = bvh_texel(u_bvh_nodes, 4 * index + 1),
          c = bvh_texel(u_bvh_nodes, 4 * index + 2), d = bvh_texel(u_bvh_nodes, 4 * index + 3);
    links = ivec4(c.zw, d.xy);
    vec3 node_origin = uintBitsToFloat(a.xyz);
    vec3 step = uintBitsToFloat(((uvec3(a.w) >> uvec3(0, 8, 16)) & 0xFFu) << 23);
    enter = vec4(0.0);
    vec4 exit = vec4(t_max);
    bvh_slabs(node_origin.x, step.x, b.x, b.w, origin.x, inv_dir.x, enter, exit);
    bvh_slabs(node_origin.y, step.y, b.y, c.x, origin.y, inv_dir.y, enter, exit);
    bvh_slabs(node_origin.z, step.z, b.z, c.y, origin.z, inv_dir.z, enter, exit);
    uvec4 hit = uvec4(lessThanEqual(enter, exit * BVH_EXIT_SCALE))
              & uvec4(notEqual(links, ivec4(BVH_EMPTY)));
    enter = mix(vec4(BVH_MISS), enter, bvec4(hit));
}

// Swaps entries i and j of (enter, links) where j's is nearer.
#define BVH_ORDER(i, j) { \
    bool swap = enter.j < enter.i; \
    float e = enter.i; int l = links.i; \
    enter.i = swap ? enter.j : e; links.i = swap ? links.j : l; \
    enter.j = swap ? e : enter.j; links.j = swap ? l : links.j; }

// One interior step: link becomes the child that the ray enters first (BVH_EMPTY if none);
// the others, entered, go on the stack farthest first, so that they pop nearest first.
// The stores are unconditional and only the pointer's increments depend on the entry: no
// branch for llvmpipe to run all ways of.
#define BVH_EXPAND(link, t_max, stack_links, stack_enter, sp) { \
    vec4 enter; ivec4 links; \
    bvh_children(link, origin, inv_dir, t_max, enter, links); \
    BVH_ORDER(x, y) BVH_ORDER(z, w) BVH_ORDER(x, z) BVH_ORDER(y, w) BVH_ORDER(y, z) \
    stack_links[sp] = links.w; stack_enter[sp] = enter.w; sp += int(enter.w != BVH_MISS); \
    stack_links[sp] = links.z; stack_enter[sp] = enter.z; sp += int(enter.z != BVH_MISS); \
    stack_links[sp] = links.y; stack_enter[sp] = enter.y; sp += int(enter.y != BVH_MISS); \
    link = enter.x != BVH_MISS ? links.x : BVH_EMPTY; }

// Both traversals run one flat loop whose every iteration may expand one interior node AND
// test one triangle of the leaf reached last: llvmpipe executes all branches of a loop body
// for its SIMD lanes anyway, so a nested per-leaf loop would only add iterations. A leaf that
// the expansion enters first starts in the same iteration (in Sponza 19 iterations per
// closest-hit ray instead of 20, for 16 expansions and 5 triangle tests).
bool trace_closest(vec3 origin, vec3 dir, float t_max, out Hit hit) {
    hit = Hit(t_max, -1, vec2(0.0));
    vec3 inv_dir = bvh_inverse_direction(dir);
    // Entered children's links and entry distances: a pop skips boxes that start beyond the
    // closest hit found since the push.
    int stack_links[BVH_STACK_SIZE];
    float stack_enter[BVH_STACK_SIZE];
    int sp = 0;
    int link = 0;
    int slot = 0, slot_end = 0;  // triangles of the current leaf still to test
    while (link != BVH_EMPTY || slot < slot_end) {
        if (link >= 0) BVH_EXPAND(link, hit.t, stack_links, stack_enter, sp)
        if (link < BVH_EMPTY && slot == slot_end) {  // else the leaf waits for the previous one
            slot = ~link >> BVH_COUNT_BITS;
            slot_end = slot + (~link & ((1 << BVH_COUNT_BITS) - 1));
            link = BVH_EMPTY;
        }
        if (slot < slot_end) {
            float t;
            vec2 uv;
            if (bvh_hit_triangle(slot, origin, dir, hit.t, t, uv) && !BVH_HOLE(slot, uv)) {
                hit = Hit(t, slot, uv);
            }
            ++slot;
        }
        while (link == BVH_EMPTY && sp > 0) {
            --sp;
            if (stack_enter[sp] < hit.t) link = stack_links[sp];
        }
    }
    return hit.triangle >= 0;
}

// Shadow rays: the same loop, returning at the first hit. Nearer children first finds
// occluders sooner here too.
bool trace_any(vec3 origin, vec3 dir, float t_max) {
    vec3 inv_dir = bvh_inverse_direction(dir);
    int stack_links[BVH_STACK_SIZE];
    float stack_enter[BVH_STACK_SIZE];
    int sp = 0;
    int link = 0;
    int slot = 0, slot_end = 0;
    while (link != BVH_EMPTY || slot < slot_end) {
        if (link >= 0) BVH_EXPAND(link, t_max, stack_links, stack_enter, sp)
        if (link < BVH_EMPTY && slot == slot_end) {
            slot = ~link >> BVH_COUNT_BITS;
            slot_end = slot + (~link & ((1 << BVH_COUNT_BITS) - 1));
            link = BVH_EMPTY;
        }
        if (slot < slot_end) {
            float t;
            vec2 uv;
            if (bvh_hit_triangle(slot, origin, dir, t_max, t, uv) && !BVH_HOLE(slot, uv)) {
                return true;
            }
            ++slot;
        }
        if (link == BVH_EMPTY && sp > 0) link = stack_links[--sp];
    }
    return false;
}

// The hit point from its barycentrics, v0 + u e1 + v e2: off the triangle's plane by a few
// ulps of its vertices, however long or grazing the ray (include/ray_offset.glsl).
vec3 hit_position(Hit hit) {
    vec3 v0, e1, e2;
    bvh_triangle_edges(hit.triangle, v0, e1, e2);
    return v0 + e1 * hit.barycentric.x + e2 * hit.barycentric.y;
}

int triangle_material(int triangle) { return int(bvh_texel(u_bvh_triangles, 3 * triangle).w); }

// Unit geometric normal, cross(e1, e2) normalised; a zero-area triangle gives +y, not NaN.
vec3 triangle_normal(int triangle) {
    vec3 n = cross(bvh_triangle_vec3(triangle, 1), bvh_triangle_vec3(triangle, 2));
    // Divided by its largest component first, so that dot(n, n) of a tiny triangle (edges
    // around 1e-10 and less) does not underflow to 0.
    float largest = max(max(abs(n.x), abs(n.y)), abs(n.z));
    return largest > 0.0 ? normalize(n / largest) : vec3(0.0, 1.0, 0.0);
}
