// What the edge stops read at every tap, packed by the G-buffer into one rgba16f texel
// instead of three fetches (position for its .w only, depth, normal), as NRD takes a packed
// normal and viewZ from the application. The temporal pass, the a-trous steps, the
// variance's spatial estimate and (as last frame's, previous_edges) the temporal
// reprojection and the gradient samples read it; app/packing.py mirrors it.
// rgba16f rather than rg32f (the same 8 bytes) so that the a-trous ping-pong's second
// signal, an rgba16f texture, can take previous_edges' memory once the temporal pass has
// read it (docs/memory.md "Edges in half floats").
// - x + y: the linear view depth as two halves, x its nearest fp16 value and y the nearest
//   fp16 value of the rest: within 2^-21 of the depth, near fp32's 2^-24 (the depth stop
//   divides far depth differences by a small derivative; fp16 alone is 2^-11); below 0.125
//   the rest is a subnormal half, within 2^-25 absolute. Depths are clamped to fp16's
//   65504.
// - z, w: the geometric normal, octahedral at 12 bits a coordinate (include/octahedral.glsl:
//   at most 0.06 degrees off, about the fp16 normal's own rounding), and a mesh class, as
//   two integers below 61440 = 15 x 4096 each: z = u + 4096 (class mod 15), w = v + 4096
//   (class / 15), classes 0..224. Each travels as the bits of a normal, finite half (never
//   a denormal a driver might flush, nor an infinity or a NaN): the integer k < 30720 as
//   the half 0x0400 + k, the rest as the negative halves 0x8400 + (k - 30720). A half's
//   round trip through a float is exact, so the integers come back exactly.
// The class is 0 without a surface and 1 + (mesh id mod 224) on one, so meshes 224 apart
// share a class: the tests that compare classes (reprojection, the variance's spatial
// estimate) then rely on the depth and normal tests alone, as SVGF without mesh ids. A
// texel the G-buffer cleared (no surface: all zero) reads as depth 0, class 0.
#include "include/octahedral.glsl"
#include "include/float_rounding.glsl"

struct Edge {
    float depth;
    vec3 normal;
    float mesh;  // the class, edge_mesh(position.w)
};

const float EDGE_NORMAL_LEVELS = 4095.0;  // 12 bits a coordinate
const uint EDGE_MESH_CLASSES = 224u;
const uint EDGE_HALF_POSITIVE = 30720u;  // the normal positive halves, 0x0400..0x7BFF

// The class of a mesh id + 1 (position.w; 0: no surface).
float edge_mesh(float mesh) {
    return mesh > 0.0 ? float(1u + (uint(mesh) - 1u) % EDGE_MESH_CLASSES) : 0.0;
}

// x >= 0 (at most 65504) to the nearest fp16 value, exactly (a driver's conversion of it
// is then exact too, whether it rounds or truncates).
float nearest_half(float x) {
    float step = float_step(vec3(x), ivec3(10), ivec3(-24)).x;
    return roundEven(x / step) * step;
}

// The integer k < 61440 as a normal, finite half.
float integer_half(uint k) {
    uint bits = k < EDGE_HALF_POSITIVE ? 0x0400u + k : 0x8400u + (k - EDGE_HALF_POSITIVE);
    return unpackHalf2x16(bits).x;
}

vec4 pack_edge(float depth, vec3 normal, float mesh) {
    float d = clamp(depth, 0.0, FP16_MAX);
    float high = nearest_half(d), rest = d - high;  // exact in fp32
    float low = sign(rest) * nearest_half(abs(rest));
    uvec2 q = uvec2(floor((octahedral_encode(normal) * 0.5 + 0.5) * EDGE_NORMAL_LEVELS
                          + 0.5));
    uint c = uint(edge_mesh(mesh));
    return vec4(high, low, integer_half(q.x + 4096u * (c % 15u)),
                integer_half(q.y + 4096u * (c / 15u)));
}

// The integer of a float that integer_half gave (0 for a cleared texel's 0), from its fp32
// bits, where a normal half's exponent is 112 more and its mantissa 13 bits higher: a few
// integer operations, cheaper on llvmpipe than packHalf2x16's conversion.
uint half_integer(float x) {
    uint bits = floatBitsToUint(x);
    return uint(max(int((bits & 0x7FFFFFFFu) >> 13) - ((112 << 10) + 0x0400), 0))
         + (bits >> 31) * EDGE_HALF_POSITIVE;
}

float edge_depth(vec4 e) { return e.x + e.y; }

Edge unpack_edge(vec4 e) {
    uint z = half_integer(e.z), w = half_integer(e.w);
    vec2 q = vec2(uvec2(z & 0xFFFu, w & 0xFFFu)) / EDGE_NORMAL_LEVELS * 2.0 - 1.0;
    return Edge(edge_depth(e), octahedral_decode(q), float((z >> 12) + 15u * (w >> 12)));
}

Edge fetch_edge(sampler2D edges, ivec2 q) { return unpack_edge(texelFetch(edges, q, 0)); }
