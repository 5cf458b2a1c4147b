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
