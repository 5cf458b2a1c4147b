// Rounding to a smaller float format before an image store or a render target takes it:
// the conversion's own rounding is the driver's (llvmpipe truncates: up to a step, half a
// step dark on average). The value is rounded here to the nearest, then a quarter step is
// added, so that a truncating and a rounding conversion store the same value.
// app/packing.py nearest_float mirrors it.

// x >= 0 (finite, within the format's range) for a format with `bits` mantissa bits whose
// subnormals are 2^min_step apart: fp16 (10, -24), r11f/g11f (6, -20), b10f (5, -19).
// The spacing of that format's values at x (include/edges.glsl rounds its depth with it).
vec3 float_step(vec3 x, ivec3 bits, ivec3 min_step) {
    ivec3 e;
    frexp(x, e);  // x = m 2^e, m in [0.5, 1): the format keeps bits + 1 bits of m
    return ldexp(vec3(1.0), max(e - bits - 1, min_step));
}

vec3 nearest_float(vec3 x, ivec3 bits, ivec3 min_step) {
    vec3 step = float_step(x, bits, min_step);
    return mix((roundEven(x / step) + 0.25) * step, x, equal(x, vec3(0.0)));
}
