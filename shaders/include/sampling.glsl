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

// Uniform direction in the hemisphere around n: pdf = 1 / (2 pi).
vec3 sample_uniform_hemisphere(vec3 n, vec2 u) {
    float cos_theta = u.x;
    float sin_theta = sqrt(max(1.0 - cos_theta * cos_theta, 0.0));
    float phi = 2.0 * PI * u.y;
    return basis_around(n) * vec3(sin_theta * cos(phi), sin_theta * sin(phi), cos_theta);
}

// Von Mises-Fisher lobe on the sphere around a unit axis (ALGORITHM.md section 6):
// pdf = kappa / (2 pi (1 - exp(-2 kappa))) exp(kappa (cos - 1)), written with exp(-2 kappa)
// so that it neither overflows at large kappa nor cancels; below VMF_KAPPA_UNIFORM it is the
// uniform sphere's 1 / (4 pi) (the limit kappa -> 0; the relative difference there < 1e-4).
const float VMF_KAPPA_UNIFORM = 1e-4;

float vmf_pdf(vec3 dir, vec3 axis, float kappa) {
    if (kappa < VMF_KAPPA_UNIFORM) return 1.0 / (4.0 * PI);
    return kappa / (2.0 * PI * (1.0 - exp(-2.0 * kappa))) * exp(kappa * (dot(dir, axis) - 1.0));
}

// Inverting the vMF's cdf in cos (Jakob 2012, "Numerically stable sampling of the von
// Mises Fisher distribution on S^2"): cos = 1 + log(u + (1 - u) exp(-2 kappa)) / kappa.
vec3 sample_vmf(vec3 axis, float kappa, vec2 u) {
    float cos_theta = kappa < VMF_KAPPA_UNIFORM ? 1.0 - 2.0 * u.x
                      : 1.0 + log(u.x + (1.0 - u.x) * exp(-2.0 * kappa)) / kappa;
    cos_theta = clamp(cos_theta, -1.0, 1.0);
    float sin_theta = sqrt(max(1.0 - cos_theta * cos_theta, 0.0));
    float phi = 2.0 * PI * u.y;
    return basis_around(axis) * vec3(sin_theta * cos(phi), sin_theta * sin(phi), cos_theta);
}
