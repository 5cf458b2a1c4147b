// What the edge stops read at every tap, packed by the G-buffer into one rg32f texel
// instead of three fetches (position for its .w only, depth, normal), as NRD takes a packed
// normal and viewZ from the application: x is the
// linear depth (fp32: the depth stop divides far depth differences by a small derivative),
// y one 32-bit word with the geometric normal, octahedral at 12 bits a coordinate
// (include/octahedral.glsl: at most 0.06 degrees off, about the fp16 normal's own
// rounding), and a mesh class. The temporal pass, the a-trous steps, the variance's spatial
// estimate and (as last frame's, previous_edges) the temporal reprojection and the gradient
// samples read it; app/packing.py mirrors it.
// (An rg32ui texel would be plainer, but moderngl 5.13 cannot set a uimage2D uniform's
// unit, and this codebase's shaders fix no binding.) The word travels as float bits that
// are always a normal, finite float (never a denormal a driver might flush, nor a NaN): the
// normal's 24 bits fill the mantissa and the sign, the exponent field is the mesh class + 1
// (1..254). The class is 0 without a surface and 1 + (mesh id mod 253) on one, so meshes
// 253 apart share a class: the tests that compare classes (reprojection, the variance's
// spatial estimate) then rely on the depth and normal tests alone, as SVGF without mesh ids.
// A texel the G-buffer cleared (no surface: the word 0, exponent field 0) reads as class 0.
#include "include/octahedral.glsl"

struct Edge {
    float depth;
    vec3 normal;
    float mesh;  // the class, edge_mesh(position.w)
};

const float EDGE_NORMAL_LEVELS = 4095.0;  // 12 bits a coordinate
const uint EDGE_MESH_CLASSES = 253u;

// The class of a mesh id + 1 (position.w; 0: no surface).
float edge_mesh(float mesh) {
    return mesh > 0.0 ? float(1u + (uint(mesh) - 1u) % EDGE_MESH_CLASSES) : 0.0;
}

vec2 pack_edge(float depth, vec3 normal, float mesh) {
    uvec2 q = uvec2(floor((octahedral_encode(normal) * 0.5 + 0.5) * EDGE_NORMAL_LEVELS
                          + 0.5));
    uint bits = q.x | q.y << 12;
    uint word = (bits & 0x7FFFFFu) | (uint(edge_mesh(mesh)) + 1u) << 23 | (bits >> 23) << 31;
    return vec2(depth, uintBitsToFloat(word));
}

Edge unpack_edge(vec2 e) {
    uint word = floatBitsToUint(e.y);
    uint bits = (word & 0x7FFFFFu) | (word >> 31) << 23;
    vec2 q = vec2(uvec2(bits & 0xFFFu, bits >> 12)) / EDGE_NORMAL_LEVELS * 2.0 - 1.0;
    return Edge(e.x, octahedral_decode(q), float(max((word >> 23) & 0xFFu, 1u) - 1u));
}

Edge fetch_edge(sampler2D edges, ivec2 q) { return unpack_edge(texelFetch(edges, q, 0).xy); }
