// What the edge stops read at every tap, packed by the temporal pass into one rgba32f texel
// instead of three G-buffer fetches (position for its .w only, depth, normal): the linear
// depth, the geometric normal's three fp16 values as the G-buffer holds them, bit for bit,
// and the mesh id (position.w, 0: no surface). The a-trous steps, the variance's spatial
// estimate and (as last frame's, previous_edges) the temporal reprojection read it.
// (An rgba32ui texel would be plainer, but moderngl 5.13 cannot set a uimage2D uniform's
// unit, and this codebase's shaders fix no binding.) The halves travel as float bits with
// bit 30 flipped: a unit normal's fp16 never sets bit 14, so the flipped word is a normal,
// finite float (never a denormal a driver might flush, nor a NaN).
struct Edge {
    float depth;
    vec3 normal;
    float mesh;
};

const uint EDGE_BIT = 0x40000000u;

vec4 pack_edge(float depth, vec3 normal, float mesh) {
    return vec4(depth, uintBitsToFloat(packHalf2x16(normal.xy) ^ EDGE_BIT),
                uintBitsToFloat(packHalf2x16(vec2(0.0, normal.z)) ^ EDGE_BIT), mesh);
}

Edge unpack_edge(vec4 e) {
    vec2 xy = unpackHalf2x16(floatBitsToUint(e.y) ^ EDGE_BIT);
    float z = unpackHalf2x16(floatBitsToUint(e.z) ^ EDGE_BIT).y;
    return Edge(e.x, vec3(xy, z), e.w);
}

Edge fetch_edge(sampler2D edges, ivec2 q) { return unpack_edge(texelFetch(edges, q, 0)); }
