// Sky radiance: an environment image (HAS_ENVIRONMENT), or a vertical gradient (a constant
// sky has equal colours).
#if HAS_ENVIRONMENT
#include "include/environment.glsl"

vec3 sky_radiance(vec3 dir) {
    return environment_radiance(dir);
}
#else
uniform vec3 u_sky_zenith;
uniform vec3 u_sky_horizon;
uniform vec3 u_sky_ground;

vec3 sky_radiance(vec3 dir) {
    float y = clamp(dir.y, -1.0, 1.0);
    return y >= 0.0 ? mix(u_sky_horizon, u_sky_zenith, y) : mix(u_sky_horizon, u_sky_ground, -y);
}
#endif
