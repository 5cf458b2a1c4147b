// Direction sampling for the lighting pass.
const float PI = 3.14159265358979;

// Orthonormal basis around a unit n (Duff et al. 2017, branchless).
mat3 basis_around(vec3 n) {
    float s = n.z >= 0.0 ? 1.0 : -1.0;
    float a = -1.0 / (s + n.z);
    float b = n.x * n.y * a;
    return mat3(vec3(1.0 + s * n.x * n.x * a, s * b, -s * n.x),
                vec3(b, s + n.y * n.y * a, -n.y), n);
}

// Cosine-weighted direction around n: pdf = cos / pi.
vec3 sample_cosine(vec3 n, vec2 u) {
    float r = sqrt(u.x);
    float phi = 2.0 * PI * u.y;
    return basis_around(n) * vec3(r * cos(phi), r * sin(phi), sqrt(max(1.0 - u.x, 0.0)));
}

// Uniform direction in the cone of half-angle acos(cos_max) around axis: pdf = 1 / solid angle.
vec3 sample_cone(vec3 axis, float cos_max, vec2 u) {
    float cos_theta = mix(1.0, cos_max, u.x);
    float sin_theta = sqrt(max(1.0 - cos_theta * cos_theta, 0.0));
    float phi = 2.0 * PI * u.y;
    return basis_around(axis) * vec3(sin_theta * cos(phi), sin_theta * sin(phi), cos_theta);
}
