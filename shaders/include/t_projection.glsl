// Projections of T onto a normal, beside the document's project_T_irradiance
// (ALGORITHM.md section 4). All return irradiance (RGB) on a plane with normal N;
// Ng is the geometric normal, the only hemisphere a surface receives light from.
#include "include/t_encoding.glsl"

// YCoCg -> RGB at the total energy Y (the first lines of project_T_irradiance).
vec3 T_rgb(T L)
{
    float Y = L.v_I.w;
    float t = Y - L.CoCg.y * 0.5;
    float B = t - L.CoCg.x * 0.5;
    return vec3(B + L.CoCg.x, L.CoCg.y + t, B);
}

// Colour per unit of luma, without the document's +1e-3 (which makes the result depend on
// the absolute scale of the light): zero where there is no energy.
vec3 T_chroma(T L)
{
    float Y = L.v_I.w;
    return Y > 0.0 ? T_rgb(L) / Y : vec3(0.0);
}

// The document's projection with its +1e-3 removed (ALGORITHM.md section 4): the same
// weights, but scale-free, so dim light is not darkened (9% at Y = 0.01, 50% at 0.001).
vec3 project_T_irradiance_scale_free(T L, vec3 N)
{
    float Y = L.v_I.w;
    float luma = max(dot(L.v_I.xyz, N), 0.0) + (Y - min(length(L.v_I.xyz), Y));
    return max(T_chroma(L) * luma, vec3(0.0));
}

// Ambient part Y - |v| spread uniformly over the whole sphere: it gives E = ambient / 4
// on any plane, instead of the document's weight 1 (2x too bright under a uniform sky).
vec3 project_T_irradiance_quarter(T L, vec3 N)
{
    float Y = L.v_I.w;
    float len_v = min(length(L.v_I.xyz), Y);
    float luma = max(dot(L.v_I.xyz, N), 0.0) + 0.25 * (Y - len_v);
    return max(T_chroma(L) * luma, vec3(0.0));
}

// Split T into one direction u of energy a plus a uniform hemisphere around Ng of energy b:
// a*u + (b/2)*Ng = v, a + b = Y. b is the smaller root of
// (3/4) b^2 + (v.Ng - 2Y) b + (Y^2 - |v|^2) = 0 (its discriminant is >= 0 when |v| <= Y).
// Returns a*u; b is an out parameter.
vec3 hemisphere_split(vec3 v, float Y, vec3 Ng, out float b)
{
    float len_v = min(length(v), Y);
    float v_n = dot(v, Ng);
    vec3 v_t = v - v_n * Ng;
    float p = 2.0 * Y - v_n;
    float c = (Y - len_v) * (Y + len_v);
    // The discriminant p^2 - 3c is (Y - 2 v.Ng)^2 + 3 |v_t|^2: written so, it has no
    // cancellation (under a uniform sky it is 0, and rounding would leave sqrt(eps) * Y).
    float disc = (Y - 2.0 * v_n) * (Y - 2.0 * v_n) + 3.0 * dot(v_t, v_t);
    // Smaller root (p - sqrt(disc)) * 2/3, written as 2c / (p + sqrt(disc)) to avoid cancellation.
    float q = p + sqrt(disc);
    b = q > 0.0 ? clamp(2.0 * c / q, 0.0, Y) : 0.0;
    return v - 0.5 * b * Ng; // a * u, with |a_u| = a = Y - b
}

// The hemisphere gives b * (1 + Ng.N) / 4 on a plane with normal N.
vec3 project_T_irradiance_hemisphere(T L, vec3 N, vec3 Ng)
{
    float b;
    vec3 a_u = hemisphere_split(L.v_I.xyz, L.v_I.w, Ng, b);
    float luma = max(dot(a_u, N), 0.0) + 0.25 * b * (1.0 + dot(Ng, N));
    return max(T_chroma(L) * luma, vec3(0.0));
}

// hemisphere_split with its direction kept in Ng's hemisphere (ALGORITHM.md section 4b).
// Where the split's u points under the surface (light from opposite sides of the horizon
// cancelled in v), T is modelled instead as the tangential part of v as one direction, a
// uniform hemisphere of energy 2 v.Ng, and the rest of Y as a uniform ring on the horizon,
// which gives ring * sin(angle(N, Ng)) / pi on a plane with normal N. Both models give
// exactly max(v.Ng, 0) on N = Ng and meet where u reaches the horizon, so the result is
// continuous in T and N; no epsilon, so it is scale-free.
vec3 project_T_irradiance_hemisphere_ring(T L, vec3 N, vec3 Ng)
{
    float Y = L.v_I.w;
    vec3 v = L.v_I.xyz;
    float b;
    vec3 a_u = hemisphere_split(v, Y, Ng, b);
    float ring = 0.0;
    if (dot(a_u, Ng) < 0.0) {
        a_u = v - dot(v, Ng) * Ng;
        b = 2.0 * max(dot(v, Ng), 0.0);
        ring = max(Y - length(a_u) - b, 0.0);
    }
    // sin(angle(N, Ng)) as |N x Ng|: exactly 0 on N = Ng, where sqrt(1 - cos^2) is not
    float luma = max(dot(a_u, N), 0.0) + 0.25 * b * (1.0 + dot(Ng, N))
               + ring * length(cross(N, Ng)) * 0.318309886183791;  // 1/pi
    return max(T_chroma(L) * luma, vec3(0.0));
}

// Only where the build chose one (the passes pass the setting as a define; the default
// lives in app/settings.py alone): an undefined PROJECTION would read as 0 in #if.
#ifdef PROJECTION

// The projection the build selected (#define PROJECTION; names from app/shared.py).
vec3 project_irradiance(T L, vec3 N, vec3 Ng)
{
#if PROJECTION == PROJECTION_DOCUMENT
    return project_T_irradiance(L, N);
#elif PROJECTION == PROJECTION_QUARTER
    return project_T_irradiance_quarter(L, N);
#elif PROJECTION == PROJECTION_HEMISPHERE
    return project_T_irradiance_hemisphere(L, N, Ng);
#elif PROJECTION == PROJECTION_DOCUMENT_SCALE_FREE
    return project_T_irradiance_scale_free(L, N);
#elif PROJECTION == PROJECTION_HEMISPHERE_RING
    return project_T_irradiance_hemisphere_ring(L, N, Ng);
#else
#error unknown PROJECTION (app/shared.py ENUMS names the values)
#endif
}
#endif
