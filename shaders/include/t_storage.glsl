// Storing the lighting signal. The document's mediump layout is rgba16f + rg16f;
// T_PRECISION_FP32 = 1 selects rgba32f + rg32f.
#include "include/t_encoding.glsl"
#include "include/encoding_defines.glsl"
#ifndef T_PRECISION_FP32
#define T_PRECISION_FP32 0
#endif
#if T_PRECISION_FP32
#define T_VI_FORMAT rgba32f
#define T_COCG_FORMAT rg32f
#define T_STORAGE_MAX T_STORAGE_MAX_FP32
#define T_STORAGE_ULP T_STORAGE_ULP_FP32
#else
#define T_VI_FORMAT rgba16f
#define T_COCG_FORMAT rg16f
#define T_STORAGE_MAX T_STORAGE_MAX_FP16
#define T_STORAGE_ULP T_STORAGE_ULP_FP16
#endif
// T_STORAGE_MAX: the largest |component| written; T_STORAGE_ULP: the relative rounding of
// stored values; T_LENGTH_MARGIN: how far (relative) |v| is kept below Y. All three come
// from app/shared.py, which says why.

bool finite_T(T t) {
    return !any(isnan(t.v_I)) && !any(isinf(t.v_I)) && !any(isnan(t.CoCg)) && !any(isinf(t.CoCg));
}

// x as the storage format will hold it (packHalf2x16 rounds as the image store does), so
// that invariants can be checked on the values actually stored.
vec4 storage_rounded(vec4 x) {
#if T_PRECISION_FP32
    return x;
#else
    return vec4(unpackHalf2x16(packHalf2x16(x.xy)), unpackHalf2x16(packHalf2x16(x.zw)));
#endif
}

// What may be written to a signal image:
// - never NaN or Inf (a non-finite value becomes zero);
// - too bright values are scaled down as a whole, which keeps direction and colour (the
//   lighting pass's pre-exposure makes this rare);
// - for T and SH, |v| <= Y holds for the stored, rounded values, so that the ambient part
//   Y - |v| is never negative: rounding v and Y independently can break it by an ulp.
T storable_T(T t) {
    if (!finite_T(t)) return T(vec4(0.0), vec2(0.0));
    vec4 a = abs(t.v_I);
    float peak = max(max(max(a.x, a.y), max(a.z, a.w)), max(abs(t.CoCg.x), abs(t.CoCg.y)));
    if (peak > T_STORAGE_MAX) t = scaleT(t, T_STORAGE_MAX / peak);
    t.v_I = storage_rounded(t.v_I);
    t.CoCg = storage_rounded(vec4(t.CoCg, 0.0, 0.0)).xy;
#if SIGNAL_IS_DIRECTIONAL
    if (!(t.v_I.w > 0.0)) return T(vec4(0.0), vec2(0.0));  // no energy: nothing to keep
    float limit = t.v_I.w * (1.0 - T_LENGTH_MARGIN);
    for (int i = 1; i <= 4 && length(t.v_I.xyz) > limit; ++i) {
        float shrink = limit / length(t.v_I.xyz) * (1.0 - 2.0 * T_STORAGE_ULP * float(i));
        t.v_I.xyz = storage_rounded(vec4(t.v_I.xyz * shrink, 0.0)).xyz;
    }
    if (length(t.v_I.xyz) > limit) t.v_I.xyz = vec3(0.0);  // denormal Y: keep the energy
#endif
    return t;
}
