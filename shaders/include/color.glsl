// Colour conversions shared by passes.
vec3 srgb_to_linear(vec3 c) {
    return mix(c / 12.92, pow((c + 0.055) / 1.055, vec3(2.4)), greaterThan(c, vec3(0.04045)));
}

float luma(vec3 rgb) {  // the Y of YCoCg, as irradiance_to_T computes it
    return dot(rgb, vec3(0.25, 0.5, 0.25));
}
