// Colour conversions shared by passes.
vec3 srgb_to_linear(vec3 c) {
    return mix(c / SRGB_SLOPE, pow((c + SRGB_OFFSET) / SRGB_SCALE, vec3(SRGB_GAMMA)),
               greaterThan(c, vec3(SRGB_DECODE_THRESHOLD)));
}

float luma(vec3 rgb) {  // the Y of YCoCg, as irradiance_to_T computes it
    return dot(rgb, LUMA_WEIGHTS);
}
