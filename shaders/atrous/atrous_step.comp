#version 430
// One a-trous wavelet step of SVGF (section 4.3): taps at spacing u_step in a 5x5 B3 spline
// (ATROUS_KERNEL_5X5) or a 3x3 binomial (ATROUS_KERNEL_3X3: (1/4, 1/2, 1/4) per axis, whose
// square is the B3; 9 taps instead of 25, as Quake II RTX's A-SVGF filters), weighted by
// edge_stopping_weight with the 3x3-blurred variance at the centre, bounded by its own
// (own_variance_bound). All signal channels (v_I and CoCg) share the weights: non-negative
// weights keep |v| <= Y. The taps' depth, normal and mesh come packed in one texel
// (include/edges.glsl, the G-buffer's).
// ATROUS_BLOCK > 0 (the step's spacing, small): each invocation filters a 2x2 block of
// pixels that spacing apart, which share most of their taps, so a block reads 36 taps
// instead of 100 (5x5; 16 instead of 36 for 3x3). ATROUS_TILE (with ATROUS_BLOCK): the
// workgroup first stages its pixels and a halo of RADIUS spacings in shared memory, each
// texel with its luma (the projection), so the taps and 9 variances read that instead of
// textures and each luma is computed once instead of once per tap. Which is faster depends
// on the CPU under llvmpipe (docs/bench/llvmpipe_loads.md). 0: one pixel per invocation.
layout(local_size_x = WORKGROUP_SIZE, local_size_y = WORKGROUP_SIZE) in;
#include "include/t_storage.glsl"
#include "include/signal_io.glsl"
#include "include/edge_stopping.glsl"
#include "include/edges.glsl"
#include "include/moments.glsl"

uniform sampler2D in_v_I;
uniform sampler2D in_CoCg;
uniform sampler2D in_variance;
uniform sampler2D in_history_length;  // the temporal pass's (frames of moments)
uniform sampler2D gb_depth_derivative;  // the centre's
uniform sampler2D gb_edges;
layout(T_VI_FORMAT) writeonly uniform image2D out_v_I;
#if SIGNAL_HAS_COCG
layout(T_COCG_FORMAT) writeonly uniform image2D out_CoCg;
#endif
layout(SCALAR_FORMAT) writeonly uniform image2D out_variance;  // include/moments.glsl

uniform int u_step;  // equal to ATROUS_BLOCK where that is > 0
uniform float u_sigma_z;
uniform float u_sigma_n;
uniform float u_sigma_l;
uniform float u_luma_stop_own;  // settings.luma_stop_own

#if ATROUS_KERNEL == ATROUS_KERNEL_5X5
const int RADIUS = 2;
const float KERNEL[3] = float[3](3.0 / 8.0, 1.0 / 4.0, 1.0 / 16.0);  // the B3 spline
#elif ATROUS_KERNEL == ATROUS_KERNEL_3X3
const int RADIUS = 1;
const float KERNEL[2] = float[2](1.0 / 2.0, 1.0 / 4.0);
#else
#error unknown ATROUS_KERNEL (app/shared.py ENUMS names the values)
#endif

bool inside(ivec2 q, ivec2 size) {
    return all(greaterThanEqual(q, ivec2(0))) && all(lessThan(q, size));
}

// What a tap reads at pixel q (inside the image): its signal, edge-stop inputs, luma and
// variance.
struct Tap {
    T signal;
    float depth;     // -1 where there is no surface
    vec3 normal;
    float luma;      // signal_luma on the tap's geometric normal (0 where no surface)
    float variance;
};

Tap read_tap(ivec2 q) {
    Tap tap;
    tap.signal = fetch_signal(in_v_I, in_CoCg, q);
    Edge edge = fetch_edge(gb_edges, q);
    bool surface = edge.mesh > 0.0;
    tap.depth = surface ? edge.depth : -1.0;
    tap.normal = edge.normal;
    tap.luma = surface ? signal_luma(tap.signal, edge.normal) : 0.0;
    tap.variance = fetch_variance(in_variance, q);
    return tap;
}

#if ATROUS_BLOCK
const int BLOCK = 2;  // pixels per invocation in x and in y
const int GROUP = BLOCK * WORKGROUP_SIZE;  // the workgroup's pixels in x and in y

// The first (top left) of the invocation's pixels: within each run of 2 spacings of columns
// and of rows, the first spacing's (ATROUS_BLOCK divides WORKGROUP_SIZE).
ivec2 first_pixel() {
    ivec2 local = ivec2(gl_LocalInvocationID.xy);
    return ivec2(gl_WorkGroupID.xy) * GROUP + local / ATROUS_BLOCK * BLOCK * ATROUS_BLOCK
         + local % ATROUS_BLOCK;
}
#else
ivec2 first_pixel() { return ivec2(gl_GlobalInvocationID.xy); }
#endif

#if ATROUS_TILE
const int HALO = RADIUS * ATROUS_BLOCK;
const int TILE_W = GROUP + 2 * HALO, TILE_H = GROUP + 2 * HALO;
// Three vec4 per texel: llvmpipe loads shared memory at a per-lane address lane by lane, at
// a cost per load that hardly depends on its width, so fewer, wider arrays read faster.
shared vec4 tile_v_I[TILE_W * TILE_H];
shared vec4 tile_CoCg_luma_variance[TILE_W * TILE_H];
shared vec4 tile_edge[TILE_W * TILE_H];

ivec2 tile_origin() { return ivec2(gl_WorkGroupID.xy) * GROUP - HALO; }

// The workgroup's pixels and their halo (texels outside the image are never read).
void stage_tile(ivec2 size) {
    ivec2 origin = tile_origin();
    for (int i = int(gl_LocalInvocationIndex); i < TILE_W * TILE_H;
         i += WORKGROUP_SIZE * WORKGROUP_SIZE) {
        ivec2 q = origin + ivec2(i % TILE_W, i / TILE_W);
        if (!inside(q, size)) continue;
        Tap tap = read_tap(q);
        tile_v_I[i] = tap.signal.v_I;
        tile_CoCg_luma_variance[i] = vec4(tap.signal.CoCg, tap.luma, tap.variance);
        tile_edge[i] = vec4(tap.depth, tap.normal);  // decoded once, here
    }
    barrier();
}

int tile_index(ivec2 q) {
    ivec2 t = q - tile_origin();
    return t.y * TILE_W + t.x;
}

Tap tap_at(ivec2 q) {
    int i = tile_index(q);
    vec4 c = tile_CoCg_luma_variance[i], e = tile_edge[i];
    return Tap(T(tile_v_I[i], c.xy), e.x, e.yzw, c.z, c.w);  // CoCg 0 without CoCg
}

float variance_at(ivec2 q) { return tile_CoCg_luma_variance[tile_index(q)].w; }
#else
Tap tap_at(ivec2 q) { return read_tap(q); }
float variance_at(ivec2 q) { return fetch_variance(in_variance, q); }
#endif

// 3x3 Gaussian of the variance: a steadier guide than one noisy value (SVGF 4.3).
float blurred_variance(ivec2 pixel, ivec2 size) {
    const float k[2] = float[2](1.0 / 4.0, 1.0 / 8.0);
    float sum = 0.0, weight_sum = 0.0;
    for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
            ivec2 q = pixel + ivec2(dx, dy);
            if (!inside(q, size)) continue;
            float w = k[abs(dx)] * k[abs(dy)];
            sum += w * variance_at(q);
            weight_sum += w;
        }
    return sum / weight_sum;
}

// The luminance stop's variance at most u_luma_stop_own x the centre's own (0: no bound),
// widened by (1 + its relative variance / LUMA_STOP_RELATIVE^2), docs/denoiser.md "Stop 20".
// The 3x3 blur brings a bright noisy neighbour's variance into a dark pixel whose own is
// small, and opens its stop to that neighbour's light (the helmet's metal). A centre of
// variance 0 (no two samples differed), of luma 0 or of fewer than LUMA_STOP_MIN_HISTORY
// frames has no reliable measure of its own noise: the blur alone, as without the bound
// (Sponza's unlit-so-far pixels and the dynamic scene's newly lit ones need it).
float own_variance_bound(Tap p, float history_length) {
    if (u_luma_stop_own <= 0.0 || p.variance <= 0.0 || p.luma <= 0.0
        || history_length < LUMA_STOP_MIN_HISTORY) return 1e30;
    float relative = p.variance / (p.luma * p.luma * (LUMA_STOP_RELATIVE * LUMA_STOP_RELATIVE));
    return u_luma_stop_own * p.variance * (1.0 + relative);
}

// A pixel's filter state: its centre, its stops' scales and its sums.
struct Filter {
    Tap p;
    float inverse_phi_luma, inverse_phi_depth;  // edge_stopping_weight's
    T sum;
    float weight_sum, variance_sum;
};

Filter start_filter(ivec2 pixel, ivec2 size) {
    Filter f;
    bool valid = inside(pixel, size);  // one outside the image passes through, unstored
    f.p = valid ? tap_at(pixel) : Tap(init_T(), -1.0, vec3(0.0), 0.0, 0.0);
    float depth_derivative = valid ? texelFetch(gb_depth_derivative, pixel, 0).x : 0.0;
    float variance = valid ? min(blurred_variance(pixel, size),
                                 own_variance_bound(f.p, texelFetch(in_history_length, pixel, 0).x))
                           : 0.0;
    f.inverse_phi_luma = 1.0 / (u_sigma_l * sqrt(max(variance, 0.0) + 1e-10));
    f.inverse_phi_depth = u_sigma_z > 0.0
        ? 1.0 / (max(depth_derivative, 1e-8) * u_sigma_z * float(u_step)) : 0.0;
    f.sum = init_T();
    f.weight_sum = f.variance_sum = 0.0;
    return f;
}

// Tap (dx, dy) of the filter (|dx| <= RADIUS), a surface texel inside the image.
void add_tap(inout Filter f, Tap tap, int dx, int dy) {
    float w = KERNEL[abs(dx)] * KERNEL[abs(dy)];
    if (dx != 0 || dy != 0)
        w *= edge_stopping_weight(f.p.depth, tap.depth,
                                  f.inverse_phi_depth / length(vec2(dx, dy)), f.p.normal,
                                  tap.normal, u_sigma_n, f.p.luma, tap.luma,
                                  f.inverse_phi_luma);
    accumulate_T(f.sum, tap.signal, w);
    f.weight_sum += w;
    f.variance_sum += w * w * tap.variance;
}

void store_filter(Filter f, ivec2 pixel, ivec2 size) {
    if (!inside(pixel, size)) return;
    bool surface = f.p.depth > 0.0;  // then the centre's weight keeps weight_sum > 0
    T stored = storable_T(surface ? scaleT(f.sum, 1.0 / f.weight_sum) : f.p.signal);
    float variance = surface ? f.variance_sum / (f.weight_sum * f.weight_sum)
                             : f.p.variance;
    imageStore(out_v_I, pixel, stored.v_I);
#if SIGNAL_HAS_COCG
    imageStore(out_CoCg, pixel, vec4(stored.CoCg, 0.0, 0.0));
#endif
    imageStore(out_variance, pixel, variance_texel(variance));
}

#if ATROUS_BLOCK
// Tap (k, r) of the block is tap (k, r) of the first pixel, (k - 1, r) of the one to its
// right, and (k, r - 1), (k - 1, r - 1) of the two below them. Written out for every k and r
// (BLOCK_ROW) rather than as two loops, which the compiler leaves rolled at this size, so
// that the four conditions fold away (0.87x the CPU ms, docs/bench/atrous_kernel.md "Stop 22").
#define BLOCK_TAP(k, r) { \
    ivec2 q = pixel + ivec2(k, r) * u_step; \
    if (inside(q, size)) { \
        Tap tap = tap_at(q); \
        if (tap.depth > 0.0) { \
            if (k <= RADIUS && r <= RADIUS) add_tap(a, tap, k, r); \
            if (k > -RADIUS && r <= RADIUS) add_tap(b, tap, k - 1, r); \
            if (k <= RADIUS && r > -RADIUS) add_tap(c, tap, k, r - 1); \
            if (k > -RADIUS && r > -RADIUS) add_tap(d, tap, k - 1, r - 1); \
        } \
    } }
#if ATROUS_KERNEL == ATROUS_KERNEL_5X5
#define BLOCK_ROW(r) BLOCK_TAP(-2, r) BLOCK_TAP(-1, r) BLOCK_TAP(0, r) BLOCK_TAP(1, r) \
                     BLOCK_TAP(2, r) BLOCK_TAP(3, r)
#define BLOCK_TAPS BLOCK_ROW(-2) BLOCK_ROW(-1) BLOCK_ROW(0) BLOCK_ROW(1) BLOCK_ROW(2) BLOCK_ROW(3)
#else
#define BLOCK_ROW(r) BLOCK_TAP(-1, r) BLOCK_TAP(0, r) BLOCK_TAP(1, r) BLOCK_TAP(2, r)
#define BLOCK_TAPS BLOCK_ROW(-1) BLOCK_ROW(0) BLOCK_ROW(1) BLOCK_ROW(2)
#endif
#endif

void main() {
    ivec2 size = imageSize(out_v_I);
#if ATROUS_TILE
    stage_tile(size);  // before any invocation leaves: all of them reach its barrier
#endif
    ivec2 pixel = first_pixel();
    ivec2 right = ivec2(u_step, 0), below = ivec2(0, u_step);
    Filter a = start_filter(pixel, size);
#if ATROUS_BLOCK
    Filter b = start_filter(pixel + right, size), c = start_filter(pixel + below, size),
           d = start_filter(pixel + right + below, size);
    BLOCK_TAPS
#else
    for (int r = -RADIUS; r <= RADIUS; ++r)
        for (int k = -RADIUS; k <= RADIUS; ++k) {
            ivec2 q = pixel + ivec2(k, r) * u_step;
            if (!inside(q, size)) continue;
            Tap tap = tap_at(q);
            if (tap.depth > 0.0) add_tap(a, tap, k, r);
        }
#endif
    store_filter(a, pixel, size);
#if ATROUS_BLOCK
    store_filter(b, pixel + right, size);
    store_filter(c, pixel + below, size);
    store_filter(d, pixel + right + below, size);
#endif
}
