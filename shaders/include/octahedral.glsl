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
// encoding e in [-1, 1] as the 16-bit level 32767 (1 + e) (at most 0.004 degrees off).
// Level 32767 is e = 0 exactly, so the axes (walls, floors) decode exactly: a tangent frame
// built on a normal whose z is a hair off 0 may flip, and the same random numbers would
// then sample other directions. The shader rounds to the level itself, plus a quarter
// level, so a driver that truncates on conversion (llvmpipe) stores the same level as one
// that rounds. Every reader decodes with fetch_normal; a texel without a surface (cleared
// to 0) reads as -z.
const float NORMAL_HALF_LEVELS = 32767.0;
const float NORMAL_LEVELS = 65535.0;  // the unsigned normalised texel's

vec2 normal_texel(vec3 n) {
    vec2 level = roundEven(octahedral_encode(n) * NORMAL_HALF_LEVELS) + NORMAL_HALF_LEVELS;
    return (level + 0.25) / NORMAL_LEVELS;
}

vec3 fetch_normal(sampler2D normals, ivec2 q) {
    vec2 level = roundEven(texelFetch(normals, q, 0).xy * NORMAL_LEVELS);
    return octahedral_decode(level / NORMAL_HALF_LEVELS - 1.0);
}
