// Sharper history resampling for the temporal pass (history_resampling = "catmull_rom"):
// the 4x4 Catmull-Rom filter TAA uses instead of the 2x2 bilinear tent, whose blur is
// applied again on every reprojection under motion and carries light into a moving
// shadow (docs/denoiser.md, "Motion (this session)"). Included after signal.glsl.

// The weights of the taps at -1, 0, 1, 2 around a fraction f in [0, 1) (they sum to 1;
// f = 0 gives (0, 1, 0, 0): an integer motion reads the history exactly, as bilinear does).
vec4 catmull_rom_weights(float f)
{
    float f2 = f * f, f3 = f2 * f;
    return vec4(-0.5 * f3 + f2 - 0.5 * f, 1.5 * f3 - 2.5 * f2 + 1.0,
                -1.5 * f3 + 2.0 * f2 + 0.5 * f, 0.5 * f3 - 0.5 * f2);
}

// The negative lobes overshoot at an edge: the result is clamped, channel by channel, to
// the range of the bilinear taps (as TAA clamps its bicubic history), then for the
// directional encodings v is shortened to |v| <= Y (the box of valid T is not all valid:
// two unit vectors' componentwise maximum is longer than either).
T clamp_to_taps(T value, T low, T high)
{
    value.v_I = clamp(value.v_I, low.v_I, high.v_I);
    value.CoCg = clamp(value.CoCg, low.CoCg, high.CoCg);
#if ENCODING != ENCODING_RGB
    float v = length(value.v_I.xyz);
    if (v > value.v_I.w) value.v_I.xyz *= max(value.v_I.w, 0.0) / v;
#endif
    return value;
}
