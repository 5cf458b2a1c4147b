// Display transform shared with app/output.py's tonemap: ACES filmic (Narkowicz 2015 fit)
// then the sRGB transfer curve.
vec3 aces_filmic(vec3 x) {
    x = max(x, vec3(0.0));
    return clamp((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0);
}

vec3 linear_to_srgb(vec3 c) {
    return mix(SRGB_SLOPE * c, SRGB_SCALE * pow(c, vec3(1.0 / SRGB_GAMMA)) - SRGB_OFFSET,
               greaterThan(c, vec3(SRGB_ENCODE_THRESHOLD)));
}
