// Environment sky (HAS_ENVIRONMENT): radiance from an equirectangular image. The mapping
// (app/environment.py direction_to_uv mirrors it): theta = pi v from +y, phi = 2 pi u, the
// image's direction (-sin(theta) sin(phi), cos(theta), sin(theta) cos(phi)), so u = 0.5 is -z;
// the rotation about +y adds rotation / 360 to u.
#include "include/sampling.glsl"

uniform sampler2D u_environment;         // radiance x intensity, row 0 = the image's top
uniform float u_environment_rotation;    // rotation in turns (degrees / 360)

vec2 environment_uv(vec3 dir) {
    // atan(0, 0) is undefined in GLSL: the poles get u = 0 (every u is the same point)
    float phi = (dir.x == 0.0 && dir.z == 0.0) ? 0.0 : atan(-dir.x, dir.z);
    float u = phi * (0.5 / PI) + u_environment_rotation;
    return vec2(u - floor(u), acos(clamp(dir.y, -1.0, 1.0)) * (1.0 / PI));
}

// Level 0, bilinear, wrapping in u (the texture repeats along x and clamps along y).
vec3 environment_radiance(vec3 dir) {
    return textureLod(u_environment, environment_uv(dir), 0.0).rgb;
}
