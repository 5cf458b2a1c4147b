// The lighting signal that temporal accumulation and SVGF filter, per ENCODING:
//   ENCODING_T   the document's T: (Y*dir, Y) + CoCg, projected at resolve (section 2).
//   ENCODING_SH  SH L1 for luma + CoCg, as in Quake II RTX. Stored in the same units as T
//                (v = sum of L/pdf * dir, Y = sum of L/pdf), since SH L1 coefficients are
//                0.488603*v and 0.282095*Y; only the projection differs.
//   ENCODING_RGB plain RGB irradiance on the shading normal, projected per sample at once;
//                v_I.rgb holds it and there is no CoCg image.
// Every filter blends the signal linearly (mix_T, accumulate_T), the same code for all.
#include "include/encoding_defines.glsl"
#include "include/t_projection.glsl"
#include "include/color.glsl"

// SH L1 irradiance (ALGORITHM.md section 4d), in T's units (the DC term's irradiance is
// Y / 4, the linear term's v / 2). The linear one is the clamped-cosine convolution
// (Ramamoorthi & Hanrahan 2001): E(N) = pi * c0 * Y00 + (2 pi / 3) * c1 . Y1(N)
// = Y / 4 + (v . N) / 2. Quake II RTX writes the same thing, doubled, as
// Y' = Y*(N.d) + 0.5*Y for one sample.
vec3 project_SH_irradiance_linear(T L, vec3 N)
{
    float luma = max(0.5 * dot(L.v_I.xyz, N) + 0.25 * L.v_I.w, 0.0);
    return max(T_chroma(L) * luma, vec3(0.0));
}

// Geomerics' non-linear reconstruction (Hazel 2010, "Reconstructing diffuse lighting from
// spherical harmonic data"): with r = |v| / Y (the L1 band's share, <= 1 for non-negative
// samples) and q = (1 + u . N) / 2, E = (Y / 4) (a + (1 - a) (p + 1) q^p), p = 1 + 2r,
// a = (1 - r) / (1 + r). Its mean over the sphere is Y / 4 for every r, it agrees with the
// linear one to first order in r, it is never negative, and for one direction (r = 1) it is
// Y q^3: exact facing the light (the linear one gives 3/4 of it), 1/8 of it at 90 degrees
// (the linear one 1/4).
vec3 project_SH_irradiance_nonlinear(T L, vec3 N)
{
    float Y = L.v_I.w, length_v = length(L.v_I.xyz);
    float luma = max(0.25 * Y, 0.0);  // no L1 band (or no light): the DC term alone
    if (Y > 0.0 && length_v > 0.0) {
        float r = min(length_v / Y, 1.0);  // filters keep |v| <= Y; rounding may not
        float q = clamp(0.5 + 0.5 * dot(L.v_I.xyz, N) / length_v, 0.0, 1.0);
        float p = 1.0 + 2.0 * r, a = (1.0 - r) / (1.0 + r);
        luma = 0.25 * Y * (a + (1.0 - a) * (p + 1.0) * pow(q, p));
    }
    return max(T_chroma(L) * luma, vec3(0.0));
}

#if defined(PROJECTION) && !defined(CHROMA)
#error a program that projects the signal needs CHROMA (app/passes/signal.py signal_defines)
#endif
#if defined(CHROMA) && CHROMA != CHROMA_DOCUMENT && CHROMA != CHROMA_IRRADIANCE
#error unknown CHROMA (app/shared.py ENUMS names the values)
#endif
#if defined(PROJECTION) && !defined(SH_IRRADIANCE)
#error a program that projects the signal needs SH_IRRADIANCE (app/passes/signal.py)
#endif
#if defined(SH_IRRADIANCE) && SH_IRRADIANCE != SH_IRRADIANCE_NONLINEAR \
    && SH_IRRADIANCE != SH_IRRADIANCE_LINEAR
#error unknown SH_IRRADIANCE (app/shared.py ENUMS names the values)
#endif

#ifdef CHROMA  // programs that encode samples or project the signal
// One lighting sample of radiance / pdf arriving from dir; ns is the shading normal, ng the
// geometric one.
T encode_sample(vec3 value, vec3 dir, vec3 ns, vec3 ng)
{
#if ENCODING == ENCODING_RGB
    return T(vec4(max(value, vec3(0.0)) * max(dot(dir, ns), 0.0), 0.0), vec2(0.0));
#else
    T sample_T = irradiance_to_T(value, dir);
#if CHROMA == CHROMA_IRRADIANCE
    // The colour weighted as the sample's irradiance on Ng is (ALGORITHM.md section 4c).
    sample_T.CoCg *= max(dot(dir, ng), 0.0);
#endif
    return sample_T;
#endif
}
#endif

#ifdef PROJECTION  // programs that project the signal (not the lighting pass)
// T with its CoCg weighted like Y, as every projection (the document's included) reads it.
// The irradiance chroma's colour per unit of luma is CoCg / v.Ng (each sample weighted by
// its Y times its cosine to Ng, whose sum is v.Ng); it is scaled by Y to read so, and kept
// within the ratios non-negative RGB can have (|Co| <= 4Y, |Cg| <= 2Y), which only a
// spatial filter mixing different Ng can leave. ALGORITHM.md section 4c.
const vec2 CHROMA_RATIO_BOUND = vec2(4.0, 2.0);  // |Co| <= 4Y, |Cg| <= 2Y

T with_document_chroma(T s, vec3 ng)
{
#if CHROMA == CHROMA_IRRADIANCE
    float v_n = dot(s.v_I.xyz, ng);
    vec2 ratio = v_n > 0.0 ? clamp(s.CoCg / v_n, -CHROMA_RATIO_BOUND, CHROMA_RATIO_BOUND)
                           : vec2(0.0);
    s.CoCg = ratio * s.v_I.w;
#endif
    return s;
}

// Irradiance on a surface with shading normal ns and geometric normal ng.
vec3 signal_irradiance(T s, vec3 ns, vec3 ng)
{
#if ENCODING == ENCODING_RGB
    return max(s.v_I.rgb, vec3(0.0));
#elif ENCODING == ENCODING_SH && SH_IRRADIANCE == SH_IRRADIANCE_LINEAR
    return project_SH_irradiance_linear(with_document_chroma(s, ng), ns);
#elif ENCODING == ENCODING_SH
    return project_SH_irradiance_nonlinear(with_document_chroma(s, ng), ns);
#else
    return project_irradiance(with_document_chroma(s, ng), ns, ng);
#endif
}

// Luminance that guides SVGF (moments and edge-stopping). It is taken on the geometric
// normal, so that the directional encodings are free to blur across normal-map detail and
// re-project it at resolve; rgb has that detail baked in already.
float signal_luma(T s, vec3 ng)
{
#if ENCODING == ENCODING_T && CHROMA == CHROMA_IRRADIANCE \
    && PROJECTION == PROJECTION_HEMISPHERE_RING
    // The same value in closed form: on N = Ng the ring projection gives max(v.Ng, 0)
    // times the chroma in both its models (include/t_projection.glsl, ALGORITHM.md section
    // 4b; the plain hemisphere projection gives more where its u falls under the surface),
    // and the irradiance chroma's
    // ratio CoCg / v.Ng (section 4c) times v.Ng is CoCg, clamped to the ratio's bounds
    // scaled by v.Ng. No square root, length or division: the a-trous steps project every
    // tap they read (10% of a step on llvmpipe, docs/bench/atrous_kernel.md "Stop 24").
    float v_n = max(dot(s.v_I.xyz, ng), 0.0);
    vec2 bound = CHROMA_RATIO_BOUND * v_n;
    return luma(max(T_rgb(T(vec4(s.v_I.xyz, v_n), clamp(s.CoCg, -bound, bound))), vec3(0.0)));
#else
    return luma(signal_irradiance(s, ng, ng));
#endif
}
#endif
