// The strategy of the hemisphere rays at the primary hit (sky rays and the first bounce's
// direction), chosen by SAMPLING (--sampling, app/shared.py): cosine around Ng, uniform
// around Ng, or guided, a one-sample mixture of a von Mises-Fisher lobe fitted to last
// frame's T and a defensive cosine part (ALGORITHM.md section 6; numpy mirror in
// app/sampling.py). Deeper bounce vertices stay cosine (lighting.comp incident_radiance).
// Every sample is weighted by 1 / primary_hemisphere_pdf, the strategy's FULL pdf (for the
// mixture: both components, the balance heuristic of one-sample MIS), which is what keeps
// the estimate unbiased; other strategies' MIS weights call it too.
#include "include/sampling.glsl"

// A mixture's lobe: its axis, concentration and weight; lobe = 0 is plain cosine.
struct Guide { vec3 axis; float kappa; float lobe; };
const Guide NO_GUIDE = Guide(vec3(0.0, 0.0, 1.0), 0.0, 0.0);

// The lobe fitted to a mean over n hemisphere samples of (y w, y), y = luma(L cos / pdf):
// (v, Y) estimates the integral of the irradiance's integrand luma(L cos) times (w, 1),
// v/|v| its mean direction and R = |v| / Y its mean resultant length. A mean of n noisy
// samples overstates |v| (isotropic noise alone gives E|v|^2 = E[y^2] / n), so |v|^2 loses
// m2 / n first (m2: the mean of y^2). kappa: Banerjee et al.'s (2005) approximation of the
// vMF's maximum-likelihood concentration on S^2, R (3 - R^2) / (1 - R^2), clamped to
// SAMPLING_KAPPA_MAX; lobe weight: R (the directional share of the energy) times
// (1 - SAMPLING_DEFENSIVE), so that at least that fraction stays cosine.
Guide guide_from_mean(vec4 v_Y, float m2, float n) {
    float len2 = dot(v_Y.xyz, v_Y.xyz);
    float signal = len2 - m2 / n;
    if (!(v_Y.w > 0.0) || !(signal > 0.0)) return NO_GUIDE;
    float len = sqrt(len2);
    float r = min(sqrt(signal) / v_Y.w, 1.0);
    float kappa = r < 1.0 ? min(r * (3.0 - r * r) / (1.0 - r * r), SAMPLING_KAPPA_MAX)
                          : SAMPLING_KAPPA_MAX;
    return Guide(v_Y.xyz / len, kappa, r * (1.0 - SAMPLING_DEFENSIVE));
}

// Of every direction on the sphere; 0 below Ng's horizon for cosine and uniform.
float primary_hemisphere_pdf(vec3 dir, vec3 ng, Guide guide) {
    float cosine = max(dot(dir, ng), 0.0) * (1.0 / PI);
#if SAMPLING == SAMPLING_COSINE
    return cosine;
#elif SAMPLING == SAMPLING_UNIFORM
    return dot(dir, ng) > 0.0 ? 1.0 / (2.0 * PI) : 0.0;
#elif SAMPLING == SAMPLING_GUIDED
    float lobe = guide.lobe > 0.0 ? vmf_pdf(dir, guide.axis, guide.kappa) : 0.0;
    return guide.lobe * lobe + (1.0 - guide.lobe) * cosine;
#else
#error unknown SAMPLING
#endif
}

// One direction from the strategy for uniform numbers u in [0, 1)^3 (u.z picks the
// mixture's component; cosine and uniform use u.xy only). The lobe may give a direction
// below Ng's horizon: the caller counts it as a sample of value 0.
vec3 primary_hemisphere_direction(vec3 ng, Guide guide, vec3 u) {
#if SAMPLING == SAMPLING_COSINE
    return sample_cosine(ng, u.xy);
#elif SAMPLING == SAMPLING_UNIFORM
    return sample_uniform_hemisphere(ng, u.xy);
#elif SAMPLING == SAMPLING_GUIDED
    return u.z < guide.lobe ? sample_vmf(guide.axis, guide.kappa, u.xy) : sample_cosine(ng, u.xy);
#else
#error unknown SAMPLING
#endif
}
