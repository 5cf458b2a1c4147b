// Ray origins off a surface (docs/ray_offset.md; the method of Wächter and Binder, "A Fast
// and Robust Method for Avoiding Self-Intersection", Ray Tracing Gems ch. 6). A point on a
// surface, computed in float, lies off the surface's plane by a few of its own rounding
// steps, and the intersection test rounds alike: so each coordinate of p moves towards the
// normal's side by RAY_OFFSET_ULPS * n_i of its own float steps (ulps, on the bit pattern),
// which is as small an offset as is safe at any distance from the world origin and at any
// angle. A coordinate near 0 has tiny steps while its error is that of the larger values
// it was computed from: where RAY_OFFSET_ULPS of its steps are less than `floor_offset`
// (the lighting pass's, from the scene's extent, a power of two), it moves by
// floor_offset * n_i instead; both are powers of two, so the threshold and the product
// are exact. app/shared.py has the constants; app/ray_offset.py offset_ray_origin mirrors
// this bit for bit.

vec3 offset_ray_origin(vec3 p, vec3 n, float floor_offset) {
    // sign(p): + on the bit pattern moves away from 0, so n_i and p_i of opposite signs step
    // towards 0; int() truncates towards 0, as the mirror's astype does.
    ivec3 steps = ivec3(sign(p) * (float(RAY_OFFSET_ULPS) * n));
    vec3 stepped = intBitsToFloat(floatBitsToInt(p) + steps);
    // RAY_OFFSET_ULPS steps of |p_i| >= 2^e are 2^(e - 23) RAY_OFFSET_ULPS >= floor_offset
    float near_zero = floor_offset * (8388608.0 / float(RAY_OFFSET_ULPS));
    return mix(stepped, p + floor_offset * n, lessThan(abs(p), vec3(near_zero)));
}
