// Importance sampling of the environment sky (docs/environment.md; app/environment.py mirrors
// it): pixel (i, j) is drawn with probability proportional to luma x sin(theta_j), as a row
// by the marginal CDF, then a column by the row's conditional CDF (binary searches), and
// uniformly within the pixel. The CDFs are inclusive prefix sums, unnormalised, built by
// shaders/environment/environment_cdf.comp: env_cdf[j] the marginal over rows (of each row's
// luma total x sin(theta_j)), env_cdf[H + j W + i] row j's over its pixels' luma.
#include "include/environment.glsl"

layout(std430, binding = ENVIRONMENT_CDF_BINDING) readonly buffer EnvironmentCdf {
    float env_cdf[];
};

// The first of env_cdf[begin], ..., env_cdf[begin + count - 1] greater than x (the last one
// where none is: x rounded up to the total).
int environment_search(int begin, int count, float x) {
    int lo = 0, hi = count - 1;
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (env_cdf[begin + mid] > x) hi = mid;
        else lo = mid + 1;
    }
    return lo;
}

// env_cdf[begin + index]'s step: the weight of that bin.
float environment_step(int begin, int index) {
    return env_cdf[begin + index] - (index > 0 ? env_cdf[begin + index - 1] : 0.0);
}

// Solid-angle pdf of a sample in pixel (i, j) at polar sine sin_theta: p(u, v) / (2 pi^2
// sin(theta)), p(u, v) the pixel's probability (the CDFs' steps, what the sampling draws)
// x W x H.
float environment_pixel_pdf(ivec2 size, int i, int j, float sin_theta) {
    float total = env_cdf[size.y - 1];
    float row_total = env_cdf[size.y + j * size.x + size.x - 1];
    if (total <= 0.0 || row_total <= 0.0 || sin_theta <= 0.0) return 0.0;
    float p_uv = environment_step(0, j) / total * environment_step(size.y + j * size.x, i)
               / row_total * float(size.x * size.y);
    return p_uv / (2.0 * PI * PI * sin_theta);
}

// The pdf of the samples at dir (for the MIS weight of a hemisphere ray that found it).
float environment_pdf(vec3 dir) {
    ivec2 size = textureSize(u_environment, 0);
    vec2 uv = environment_uv(dir);
    return environment_pixel_pdf(size, min(int(uv.x * float(size.x)), size.x - 1),
                                 min(int(uv.y * float(size.y)), size.y - 1),
                                 sqrt(max(1.0 - dir.y * dir.y, 0.0)));
}

// A direction drawn by the CDFs for uniform numbers xi, and its pdf: the drawn pixel's, not
// environment_pdf(dir), which float rounding may put in a neighbour where dir lies on a
// pixel's edge (a dark neighbour's pdf would make the sample a firefly); false where the
// environment is black.
bool sample_environment(vec2 xi, out vec3 dir, out float pdf) {
    ivec2 size = textureSize(u_environment, 0);
    float total = env_cdf[size.y - 1];
    if (total <= 0.0) return false;
    float x = xi.x * total;
    int j = environment_search(0, size.y, x);
    int row = size.y + j * size.x;
    float y = xi.y * env_cdf[row + size.x - 1];
    int i = environment_search(row, size.x, y);
    float row_weight = environment_step(0, j), weight = environment_step(row, i);
    if (row_weight <= 0.0 || weight <= 0.0) return false;
    float dv = clamp((x - (j > 0 ? env_cdf[j - 1] : 0.0)) / row_weight, 0.0, 1.0);
    float du = clamp((y - (i > 0 ? env_cdf[row + i - 1] : 0.0)) / weight, 0.0, 1.0);
    float phi = 2.0 * PI * ((float(i) + du) / float(size.x) - u_environment_rotation);
    float theta = PI * (float(j) + dv) / float(size.y);
    float sin_theta = sin(theta);
    dir = vec3(-sin_theta * sin(phi), cos(theta), sin_theta * cos(phi));
    pdf = environment_pixel_pdf(size, i, j, sin_theta);
    return pdf > 0.0;
}
