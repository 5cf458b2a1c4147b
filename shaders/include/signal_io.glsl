// Reading and writing the lighting signal: v_I always, CoCg where the encoding has it.
// Inputs come through texture units, outputs through image units; app/passes/base.py binds
// both by uniform name (no shader fixes a unit).
#include "include/signal.glsl"

T fetch_signal(sampler2D v_I, sampler2D CoCg, ivec2 pixel)
{
#if SIGNAL_HAS_COCG
    return T(texelFetch(v_I, pixel, 0), texelFetch(CoCg, pixel, 0).xy);
#else
    return T(texelFetch(v_I, pixel, 0), vec2(0.0));
#endif
}
