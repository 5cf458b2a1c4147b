// Image formats of stored T (the document's mediump layout is rgba16f + rg16f).
#include "include/t_encoding.glsl"
// T_PRECISION_FP32 = 1 selects rgba32f + rg32f.
#ifndef T_PRECISION_FP32
#define T_PRECISION_FP32 0
#endif
#if T_PRECISION_FP32
#define T_VI_FORMAT rgba32f
#define T_COCG_FORMAT rg32f
#else
#define T_VI_FORMAT rgba16f
#define T_COCG_FORMAT rg16f
#endif

// Largest Y, |Co| or |Cg| written to storage: fp16 tops out at 65504 (ALGORITHM.md section 3).
#if T_PRECISION_FP32
#define T_STORAGE_MAX 1e30
#else
#define T_STORAGE_MAX 60000.0
#endif

// What may be written to a T image: never NaN or Inf; too bright values are scaled down as
// a whole, which keeps direction and colour. The lighting pass's pre-exposure makes this rare.
T storable_T(T t) {
    bool finite = !any(isnan(t.v_I)) && !any(isinf(t.v_I))
               && !any(isnan(t.CoCg)) && !any(isinf(t.CoCg));
    if (!finite) return T(vec4(0.0), vec2(0.0));
    vec4 a = abs(t.v_I);  // for T, |v| <= Y; for rgb, v_I.rgb is the colour itself
    float peak = max(max(max(a.x, a.y), max(a.z, a.w)), max(abs(t.CoCg.x), abs(t.CoCg.y)));
    return peak > T_STORAGE_MAX ? T(t.v_I * (T_STORAGE_MAX / peak), t.CoCg * (T_STORAGE_MAX / peak))
                                : t;
}
