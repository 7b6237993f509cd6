/* displacement.cl — displacement of the analytic torus along its normal, with the exact normal
 * (docs/conventions.md, "Displacement"; the NumPy reference is normaltools/reference/displacement.py).
 *
 * One work-item per distinct grid vertex (the host copies results onto the seam duplicates, so
 * they are bit-identical by construction and the mesh cannot crack). For (s, t), uv = (a s, b t):
 *
 *   H = k h(u, v),  P' = P + H N
 *   A_s = 1 + H κ_s, A_t = 1 + H κ_t,  κ_s = cos 2πt / (M + N cos 2πt), κ_t = 1/N
 *   g_s = H_s / |P_s|, g_t = H_t / |P_t|   (H_s = k a ∂h/∂u, H_t = k b ∂h/∂v)
 *   N' = normalize(A_s A_t N − A_s g_t B − A_t g_s T)
 *
 * which is P'_s × P'_t / (|P_s||P_t|): N − g_s/A_s T − g_t/A_t B times A_s A_t, so it stays
 * the true geometric normal where the surface folds (A_s <= 0 or A_t <= 0, flagged FOLDED). A
 * normal of length <= COLLAPSE_TOLERANCE (collapsed surface) falls back to N (DEGENERATE_NORMAL). The tangent is the displaced
 * surface's +u direction sign(a)·P'_s/|P_s| = sign(a)(A_s T + g_s N), projected onto the plane of N'
 * (twice, as in frames.cl; only round-off is removed) and normalized; if it collapses it becomes
 * the Duff et al. vector of N'.
 *
 * h is the periodic uniform cubic B-spline through the texel centres (C², so N' exists): texel
 * column x = u W − 0.5, row y = (1 − v) H − 0.5 (v up, row 0 on top), taps floor(x) − 1 .. + 2
 * wrapped modulo the map size (repeat). ∂h/∂u = W ∂h/∂x, ∂h/∂v = −H ∂h/∂y. The map arrives
 * prefiltered to the vertex spacing (host side, a periodic Gaussian).
 */
/* real, wrap_index */
#include "common.h"
/* PARALLEL_TOLERANCE, duff_first_vector */
#include "frames.h"
/* torus_at */
#include "torus.h"

#define FLAG_FOLDED 1
#define FLAG_DEGENERATE_NORMAL 2
/* |product| = displaced area element / undisplaced one; below this N' is round-off. */
#define COLLAPSE_TOLERANCE ((real)1e-6)

/* Cubic B-spline weights w[0..3] for the taps at −1, 0, +1, +2 and their derivatives d[0..3]. */
inline void bspline_weights(const real f, real *w, real *d)
{
    const real one = (real)1 - f;
    w[0] = one * one * one / (real)6;
    w[1] = ((real)3 * f * f * f - (real)6 * f * f + (real)4) / (real)6;
    w[2] = ((real)-3 * f * f * f + (real)3 * f * f + (real)3 * f + (real)1) / (real)6;
    w[3] = f * f * f / (real)6;
    d[0] = -(one * one) / (real)2;
    d[1] = ((real)3 * f * f - (real)4 * f) / (real)2;
    d[2] = ((real)-3 * f * f + (real)2 * f + (real)1) / (real)2;
    d[3] = f * f / (real)2;
}

__kernel void displace_torus(__global const real *parameters, __global const real *height,
                             const int rows, const int columns, const real major, const real minor,
                             const real scale, const real a, const real b, const uint count,
                             __global real *positions, __global real *normals,
                             __global real *tangents, __global real *displacement,
                             __global uchar *flags)
{
    const uint i = get_global_id(0);
    if (i >= count)
        return;
    const real s = parameters[2 * i], t = parameters[2 * i + 1];
    const torus_point p = torus_at(s, t, major, minor);

    /* Sample h, ∂h/∂x, ∂h/∂y of the B-spline (4 × 4 taps). */
    const real x = a * s * (real)columns - (real)0.5;
    const real y = ((real)1 - b * t) * (real)rows - (real)0.5;
    const real x0 = floor(x), y0 = floor(y);
    real wx[4], dx[4], wy[4], dy[4];
    bspline_weights(x - x0, wx, dx);
    bspline_weights(y - y0, wy, dy);
    real h = 0, h_x = 0, h_y = 0;
    for (int m = 0; m < 4; ++m) {
        const int row = wrap_index((int)y0 + m - 1, rows);
        for (int n = 0; n < 4; ++n) {
            const real texel = height[row * columns + wrap_index((int)x0 + n - 1, columns)];
            h += wy[m] * wx[n] * texel;
            h_x += wy[m] * dx[n] * texel;
            h_y += dy[m] * wx[n] * texel;
        }
    }
    const real moved = scale * h;
    const real derivative_s = scale * ((real)columns * h_x) * a;
    const real derivative_t = scale * (-(real)rows * h_y) * b;
    const real g_s = derivative_s / ((real)2 * REAL_PI * p.ring);
    const real g_t = derivative_t / ((real)2 * REAL_PI * minor);
    const real a_s = (real)1 + moved * (p.bitangent.z / p.ring); /* κ_s = cos 2πt / ring */
    const real a_t = (real)1 + moved / minor;
    uchar flag = (a_s > 0 && a_t > 0) ? 0 : FLAG_FOLDED;

    const real3 product = (a_s * a_t) * p.normal - (a_s * g_t) * p.bitangent - (a_t * g_s) * p.tangent;
    const real product_length = length(product);
    real3 n = p.normal;
    if (product_length > COLLAPSE_TOLERANCE)
        n = product / product_length;
    else
        flag |= FLAG_DEGENERATE_NORMAL;

    /* +u on the displaced surface: sign(a)·P'_s/|P_s| = sign(a)(A_s T + g_s N), already ⟂ N' but for
     * round-off, which the two projections remove. */
    real3 candidate = copysign((real)1, a) * (a_s * p.tangent + g_s * p.normal);
    candidate -= dot(candidate, n) * n;
    candidate -= dot(candidate, n) * n;
    const real candidate_length = length(candidate);
    const real3 tangent =
        candidate_length > PARALLEL_TOLERANCE ? candidate / candidate_length : duff_first_vector(n);

    vstore3(p.position + moved * p.normal, i, positions);
    vstore3(n, i, normals);
    vstore3(tangent, i, tangents);
    displacement[i] = moved;
    flags[i] = flag;
}
