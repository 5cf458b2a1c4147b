#version 430
// The environment sky's sampling CDFs (layout: include/environment_sampling.glsl), built once
// on loading (app/gpu_scene.py environment_cdf). ROWS = 1: one invocation per image row sums
// its pixels' luma in order; ROWS = 0: one invocation sums the rows' totals x sin(theta_j),
// theta_j at the row's centre. Sequential fp32 sums, as app/environment.py build_cdf.
layout(local_size_x = 64) in;
#include "include/sampling.glsl"

uniform sampler2D u_environment;
layout(std430, binding = ENVIRONMENT_CDF_BINDING) buffer EnvironmentCdf { float env_cdf[]; };

void main() {
    ivec2 size = textureSize(u_environment, 0);
    int j = int(gl_GlobalInvocationID.x);
#if ROWS
    if (j >= size.y) return;
    float sum = 0.0;
    for (int i = 0; i < size.x; ++i) {
        sum += dot(LUMA_WEIGHTS, texelFetch(u_environment, ivec2(i, j), 0).rgb);
        env_cdf[size.y + j * size.x + i] = sum;
    }
#else
    if (j != 0) return;
    float sum = 0.0;
    for (int row = 0; row < size.y; ++row) {
        sum += env_cdf[size.y + row * size.x + size.x - 1]
             * sin(PI * (float(row) + 0.5) / float(size.y));
        env_cdf[row] = sum;
    }
#endif
}
