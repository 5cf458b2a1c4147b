// What the a-trous edge stops read at every tap, packed by the temporal pass into one
// rgba32f texel instead of three G-buffer fetches (position for its .w only, depth, normal):
// (linear depth, or -1 where there is no surface; the geometric normal as the G-buffer holds
// it). (An rgba32ui texel could also hold the mesh id, but moderngl 5.13 cannot set a
// uimage2D uniform's unit, and this codebase's shaders fix no binding.)
struct Edge {
    float depth;  // > 0 on a surface
    vec3 normal;
};

vec4 pack_edge(float depth, vec3 normal, float mesh) {
    return vec4(mesh > 0.0 ? depth : -1.0, normal);
}

Edge fetch_edge(sampler2D edges, ivec2 q) {
    vec4 e = texelFetch(edges, q, 0);
    return Edge(e.x, e.yzw);
}
