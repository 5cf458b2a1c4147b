// The strategy of the hemisphere rays at the primary hit (sky rays and the first bounce's
// direction), chosen by SAMPLING (--sampling, app/shared.py): cosine around Ng, uniform
// around Ng, guided, a one-sample mixture of a von Mises-Fisher lobe fitted to last
// frame's T and a defensive cosine part, or guided_histogram, a one-sample mixture of a
// histogram over GUIDE_RINGS x GUIDE_SECTORS bins of equal cosine measure learned from the
// last frames' samples and a defensive uniform part (ALGORITHM.md section 6; numpy mirror in
// app/sampling.py). Deeper bounce vertices stay cosine (lighting.comp incident_radiance).
// Every sample is weighted by 1 / primary_hemisphere_pdf, the strategy's FULL pdf (for the
// mixture: both components, the balance heuristic of one-sample MIS), which is what keeps
// the estimate unbiased; other strategies' MIS weights call it too.
#include "include/sampling.glsl"

// A guide's running mean as the lighting pass keeps it (lighting.comp), one mat4 for
// both guided strategies (with a mean square beside it): guided's (y w, y) in column 0,
// guided_histogram's per-bin means of y in the 16 entries, bin b at [b / 4][b % 4].
#define SAMPLING_IS_GUIDED (SAMPLING == SAMPLING_GUIDED || SAMPLING == SAMPLING_GUIDED_HISTOGRAM)

#if SAMPLING == SAMPLING_GUIDED_HISTOGRAM
// Bins over the cosine-warped square of sample_cosine's numbers (u.x = sin^2 theta in rings,
// u.y = phi / 2 pi in sectors, in basis_around(ng)): each holds 1 / GUIDE_BINS of the cosine
// measure, so a density constant on the square within each bin is cos / pi x GUIDE_BINS x
// the bin's probability, and the probabilities 1 / GUIDE_BINS are cosine itself. Where the
// shading normal leans from Ng, mixed with SAMPLING_UNIFORM_SHARE of uniform directions
// (guide_uniform_share), so that the pdf is at least that share over 2 pi: a sample's weight
// L cos_s / pdf stays bounded there, where under any pdf shaped like cos_g it is not
// (L pi cos_s / cos_g near Ng's horizon; docs/bench/sampling.md). Where N = Ng the
// histogram's own weights are bounded (at most pi L / (GUIDE_BINS min p_b)).
const int GUIDE_BINS = GUIDE_RINGS * GUIDE_SECTORS;
// each bin's probability, the defensive share included; the uniform part's share
struct Guide { mat4 p; float uniform_share; };
const Guide NO_GUIDE = Guide(mat4(vec4(1.0 / float(GUIDE_BINS)), vec4(1.0 / float(GUIDE_BINS)),
                                  vec4(1.0 / float(GUIDE_BINS)), vec4(1.0 / float(GUIDE_BINS))),
                             0.0);

// SAMPLING_UNIFORM_SHARE where the shading normal leans from Ng by more than
// acos(SAMPLING_TILT_COS) (normal maps, interpolated vertex normals), else 0.
float guide_uniform_share(vec3 shading, vec3 ng) {
    return dot(shading, ng) < SAMPLING_TILT_COS ? SAMPLING_UNIFORM_SHARE : 0.0;
}

#if GUIDE_RINGS != 4 || GUIDE_SECTORS != 4
#error the histogram's bins are a mat4: 4 rings (its columns) of 4 sectors (quadrants)
#endif

// The bin of a direction above Ng's horizon: its ring from sin^2 theta, its sector the
// quadrant of phi in [0, 2 pi) (no atan: 4 sectors are the quadrants of (x, y)).
int guide_bin(vec3 dir, vec3 ng) {
    mat3 frame = basis_around(ng);
    float x = dot(dir, frame[0]), y = dot(dir, frame[1]), z = dot(dir, ng);
    int ring = min(int(max(1.0 - z * z, 0.0) * float(GUIDE_RINGS)), GUIDE_RINGS - 1);
    int sector = y >= 0.0 ? (x > 0.0 ? 0 : 1) : (x < 0.0 ? 2 : 3);
    return ring * GUIDE_SECTORS + sector;
}

// How many of the first three of `cumulative` are at most `pick`: the index of the first
// that exceeds it, 3 if none does.
int count_at_most(vec4 cumulative, float pick) {
    return int(dot(vec3(lessThanEqual(cumulative.xyz, vec3(pick))), vec3(1.0)));
}

// The guide from the per-bin means of n samples' y = luma(L cos / pdf) (each estimates the
// bin's share of the irradiance's integrand; negative means, from next-event samples under
// the horizon, count as 0) and their mean y^2, m2. Their effective sample size
// n_eff = n Y^2 / m2 (Y: the bins' sum; Kish's, for a mean of weighted samples) is how many
// samples' worth of evidence the histogram holds: a dark pixel whose 144 samples hold 3
// hits of the sky holds 3, however many zeros came with them. The bins' shares are the
// posterior mean under SAMPLING_GUIDE_PRIOR pseudo-samples spread evenly (a Dirichlet
// prior): (n_eff share + prior / bins) / (n_eff + prior); then SAMPLING_DEFENSIVE of
// cosine is mixed in.
Guide guide_from_bins(mat4 mean, float m2, float n) {
    mat4 w = mean;
    float total = 0.0;
    for (int c = 0; c < 4; ++c) {
        w[c] = max(w[c], vec4(0.0));
        total += dot(w[c], vec4(1.0));
    }
    if (!(total > 0.0) || isinf(total) || !(m2 > 0.0)) return NO_GUIDE;  // share: the caller's
    float evidence = min(n * total * total / m2, n);  // n_eff <= n (rounding aside)
    float learned = (1.0 - SAMPLING_DEFENSIVE) * evidence / (evidence + SAMPLING_GUIDE_PRIOR);
    float even = (1.0 - learned) / float(GUIDE_BINS);  // the prior's share and cosine's
    Guide guide;
    for (int c = 0; c < 4; ++c) guide.p[c] = w[c] * (learned / total) + even;
    return guide;
}
#else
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
#endif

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
#elif SAMPLING == SAMPLING_GUIDED_HISTOGRAM
    if (!(cosine > 0.0)) return 0.0;
    int b = guide_bin(dir, ng);
    return (1.0 - guide.uniform_share) * cosine * float(GUIDE_BINS) * guide.p[b / 4][b % 4]
           + guide.uniform_share / (2.0 * PI);
#else
#error unknown SAMPLING
#endif
}

// One direction from the strategy for uniform numbers u in [0, 1)^3 (u.z picks the
// mixture's component or the histogram's bin; cosine and uniform use u.xy only). The lobe
// may give a direction below Ng's horizon: the caller counts it as a sample of value 0.
vec3 primary_hemisphere_direction(vec3 ng, Guide guide, vec3 u) {
#if SAMPLING == SAMPLING_COSINE
    return sample_cosine(ng, u.xy);
#elif SAMPLING == SAMPLING_UNIFORM
    return sample_uniform_hemisphere(ng, u.xy);
#elif SAMPLING == SAMPLING_GUIDED
    return u.z < guide.lobe ? sample_vmf(guide.axis, guide.kappa, u.xy) : sample_cosine(ng, u.xy);
#elif SAMPLING == SAMPLING_GUIDED_HISTOGRAM
    // u.z picks uniform (below the uniform share) or the bin by its probability, u.xy a
    // direction of it (uniform) or a point of it on the cosine-warped square.
    if (u.z < guide.uniform_share) return sample_uniform_hemisphere(ng, u.xy);
    // The bin in two steps without a loop: the ring (a column) by the rings' cumulative
    // probabilities, then the sector within it.
    float pick = (u.z - guide.uniform_share) / (1.0 - guide.uniform_share);
    vec4 rings = vec4(1.0) * guide.p;  // each column's sum
    vec4 below = vec4(rings.x, rings.x + rings.y, rings.x + rings.y + rings.z, 1.0);
    int ring = count_at_most(below, pick);
    vec4 column = guide.p[ring];
    float start = ring > 0 ? below[ring - 1] : 0.0;
    vec4 within = start + vec4(column.x, column.x + column.y, column.x + column.y + column.z,
                               1.0);
    int sector = count_at_most(within, pick);
    return sample_cosine(ng, (vec2(ring, sector) + u.xy) / vec2(GUIDE_RINGS, GUIDE_SECTORS));
#else
#error unknown SAMPLING
#endif
}
