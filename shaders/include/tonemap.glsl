// Display transform: ACES filmic (Narkowicz 2015 fit) then the sRGB transfer curve; the
// constants come from app/shared.py, whose aces_filmic/linear_to_srgb app/output.py uses.
vec3 aces_filmic(vec3 x) {
    x = max(x, vec3(0.0));
    return clamp((x * (ACES_A * x + ACES_B)) / (x * (ACES_C * x + ACES_D) + ACES_E), 0.0, 1.0);
}

vec3 linear_to_srgb(vec3 c) {
    return mix(SRGB_SLOPE * c, SRGB_SCALE * pow(c, vec3(1.0 / SRGB_GAMMA)) - SRGB_OFFSET,
               greaterThan(c, vec3(SRGB_ENCODE_THRESHOLD)));
}
