// History rectification and firefly suppression (issue 12; NRD RELAX, TAA): a signal is
// brought into a luma range by scaling ALL of it (v_I and CoCg) by one factor s >= 0, so
// the direction and the chroma keep their ratio to Y and |v| <= Y holds for T (scaleT).
// A signal of luma <= 0 cannot be scaled up to a positive bound and is returned as it is.
// Included after signal.glsl (T, scaleT, the ENCODING defines).

T clamp_signal_luma(T value, float luma, float low, float high)
{
    float target = clamp(luma, low, max(low, high));
    if (!(luma > 0.0) || target == luma) return value;
    return scaleT(value, target / luma);
}

// A luma linear in the signal, so that a blend's is the blend of its samples' (a projected
// luma is not: the projections of T are not linear), for comparing a history with the
// statistics of single samples: Y for t and sh, the luma of the irradiance for rgb.
float linear_luma(T s)
{
#if ENCODING == ENCODING_RGB
    return dot(s.v_I.rgb, LUMA_WEIGHTS);
#else
    return s.v_I.w;
#endif
}
