// Octahedral unit-vector encoding (Meyer et al. 2010; Cigolle et al. 2014, "A Survey of
// Efficient Representations for Independent Unit Vectors"): the sphere folded onto the
// octahedron |x| + |y| + |z| = 1 and unfolded to the square [-1, 1]^2, so two numbers hold a
// direction with nearly uniform precision. app/packing.py mirrors it in numpy.

vec2 sign_not_zero(vec2 v) { return vec2(v.x >= 0.0 ? 1.0 : -1.0, v.y >= 0.0 ? 1.0 : -1.0); }

// n: a unit vector (the zero vector, a pixel without a surface, encodes as +z).
vec2 octahedral_encode(vec3 n) {
    vec2 p = n.xy / max(abs(n.x) + abs(n.y) + abs(n.z), 1e-20);
    return n.z < 0.0 ? (1.0 - abs(p.yx)) * sign_not_zero(p) : p;
}

vec3 octahedral_decode(vec2 e) {
    vec3 n = vec3(e, 1.0 - abs(e.x) - abs(e.y));
    if (n.z < 0.0) n.xy = (1.0 - abs(n.yx)) * sign_not_zero(n.xy);
    return normalize(n);
}

// The G-buffer's normal targets (rg16, unsigned normalised: app/passes/gbuffer.py): the
// encoding mapped to [0, 1] at 16 bits a coordinate (at most 0.004 degrees off). The shader
// rounds to the level itself, plus a quarter level, so a driver that truncates on conversion
// (llvmpipe) stores the same level as one that rounds. Every reader decodes with
// fetch_normal; a texel without a surface (cleared to 0) reads as -z.
const float NORMAL_LEVELS = 65535.0;

vec2 normal_texel(vec3 n) {
    return (roundEven((octahedral_encode(n) * 0.5 + 0.5) * NORMAL_LEVELS) + 0.25) / NORMAL_LEVELS;
}

vec3 fetch_normal(sampler2D normals, ivec2 q) {
    return octahedral_decode(texelFetch(normals, q, 0).xy * 2.0 - 1.0);
}
