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
// The hemisphere gives b * (1 + Ng.N) / 4 on a plane with normal N.
vec3 project_T_irradiance_hemisphere(T L, vec3 N, vec3 Ng)
{
    float Y = L.v_I.w;
    vec3 v = L.v_I.xyz;
    float len2_v = min(dot(v, v), Y * Y);
    float p = 2.0 * Y - dot(v, Ng);
    float disc = max(p * p - 3.0 * (Y * Y - len2_v), 0.0);
    // Smaller root (p - sqrt(disc)) * 2/3, written as 2c / (p + sqrt(disc)) to avoid cancellation.
    float q = p + sqrt(disc);
    float b = q > 0.0 ? clamp(2.0 * (Y * Y - len2_v) / q, 0.0, Y) : 0.0;
    vec3 a_u = v - 0.5 * b * Ng; // a * u, with |a_u| = a = Y - b
    float luma = max(dot(a_u, N), 0.0) + 0.25 * b * (1.0 + dot(Ng, N));
    return max(T_chroma(L) * luma, vec3(0.0));
}

#ifndef PROJECTION
#define PROJECTION PROJECTION_DOCUMENT
#endif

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
#else
#error unknown PROJECTION (app/shared.py ENUMS names the values)
#endif
}
