// Reading and writing the lighting signal: v_I always, CoCg where the encoding has it.
// Inputs come through texture units, outputs through image units; app/passes/base.py binds
// both by uniform name (no shader fixes a unit).
#include "include/signal.glsl"

// A stored (pre-exposed) signal as irradiance in physical units. The pre-exposure is
// divided out BEFORE projecting: it only keeps fp16 in range, and the document's projection
// (its +1e-3) is not scale-free, so projecting first would make the image depend on it.
#ifdef PROJECTION
vec3 physical_irradiance(T stored, float inverse_exposure, vec3 ns, vec3 ng)
{
    return signal_irradiance(scaleT(stored, inverse_exposure), ns, ng);
}
#endif

T fetch_signal(sampler2D v_I, sampler2D CoCg, ivec2 pixel)
{
#if SIGNAL_HAS_COCG
    return T(texelFetch(v_I, pixel, 0), texelFetch(CoCg, pixel, 0).xy);
#else
    return T(texelFetch(v_I, pixel, 0), vec2(0.0));
#endif
}
