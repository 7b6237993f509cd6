/* integrate.cl — the per-texel step of normal → height: slopes (docs/conventions.md,
 * "Normal → height").
 *
 *   p = ∂h/∂col = −n.x / (s·n.z),   q = ∂h/∂row = +n.y / (s·n.z)   (OpenGL; Y_SIGN = −1: DirectX)
 *
 * with s the strength in texels. A texel with n.z ≤ MIN_Z·|n| (beyond 89.94°, or zero length)
 * has no finite slope: p = q = 0 there and its flag in `invalid` is set. The FFT and the
 * spectral division run on the host (scipy.fft); this kernel writes the float64 slope planes
 * they read when the device has doubles, float otherwise (REAL_IS_DOUBLE, common.h).
 */
#include "common.h"

#define MIN_Z 1e-3f

__kernel void slopes(__global const float *normals, const int count, const real inverse_strength,
                     const real y_sign, __global real *p, __global real *q, __global uchar *invalid)
{
    const int i = get_global_id(0);
    if (i >= count)
        return;
    const float3 n = vload3(i, normals);
    const float length = sqrt(dot(n, n));
    const int bad = !(n.z > MIN_Z * length);
    const real z = bad ? (real)1 : (real)n.z;
    const real scale = inverse_strength / z;
    p[i] = bad ? (real)0 : -(real)n.x * scale;
    q[i] = bad ? (real)0 : y_sign * (real)n.y * scale;
    invalid[i] = (uchar)bad;
}

/* ---- the spectral division, one work item per row of frequencies ----------------------------
 *
 * The frequency responses are written in closed form from each filter's taps (FILTER_* define):
 * along an axis the derivative responds d(ω) — a difference h[c+j] − h[c−j] gives 2i·sin(jω),
 * the forward difference e^{iω} − 1, the ideal derivative iω (0 at an even length's Nyquist
 * bin) — and the smoothing across it R(ω) (a symmetric tap pair gives 2cos(jω)). So
 * Dc = d(ωc)·R(ωr) and Dr = d(ωr)·R(ωc). A frequency is determined where
 * |Dc|² + |Dr|² ≥ MIN_GAIN_SQUARED·(ωc² + ωr²) (and > 0), the mean never.
 * The reference measures the responses instead (DFT of the filter applied to an impulse).
 */
#if !defined(FILTER_SPECTRAL) && !defined(FILTER_FORWARD) && !defined(FILTER_CENTRAL) && \
    !defined(FILTER_SOBEL3) && !defined(FILTER_SCHARR) && !defined(FILTER_PREWITT) && !defined(FILTER_SOBEL5)
#define FILTER_SPECTRAL
#endif
#ifndef MIN_GAIN_SQUARED
#define MIN_GAIN_SQUARED 1e-6
#endif

/* d(ω) as (real, imaginary); `index` of `n` bins tells the ideal derivative's Nyquist bin */
inline real2 derivative(real w, int index, int n)
{
#if defined(FILTER_SPECTRAL)
    return (real2)(0, 2 * index == n ? (real)0 : w);
#elif defined(FILTER_FORWARD)
    return (real2)(cos(w) - 1, sin(w));
#elif defined(FILTER_SOBEL5)
    return (real2)(0, sin(w) / 2 + sin(2 * w) / 4);
#else
    return (real2)(0, sin(w));
#endif
}

inline real smoothing(real w)
{
#if defined(FILTER_SOBEL3)
    return (1 + cos(w)) / 2;
#elif defined(FILTER_SCHARR)
    return (10 + 6 * cos(w)) / 16;
#elif defined(FILTER_PREWITT)
    return (1 + 2 * cos(w)) / 3;
#elif defined(FILTER_SOBEL5)
    return (6 + 8 * cos(w) + 2 * cos(2 * w)) / 16;
#else
    return 1;
#endif
}

inline real2 complex_multiply(real2 a, real2 b) { return (real2)(a.x * b.x - a.y * b.y, a.x * b.y + a.y * b.x); }
inline real2 conjugate(real2 a) { return (real2)(a.x, -a.y); }
inline real magnitude_squared(real2 a) { return a.x * a.x + a.y * a.y; }

/* The column responses, once per call rather than once per row: table[k] = (Re d(ω), Im d(ω),
 * R(ω), ω) at ω = k·step, `n` bins for the ideal derivative's Nyquist rule. */
__kernel void axis_responses(const int count, const int n, const real step, __global real4 *table)
{
    const int k = get_global_id(0);
    if (k >= count)
        return;
    const real w = (real)k * step;
    const real2 d = derivative(w, k, n);
    table[k] = (real4)(d.x, d.y, smoothing(w), w);
}

/* Periodic (wrap): P and Q are the rfft2 half spectra, (height, width/2 + 1) complex; P is
 * replaced by H. Row sums of the misfit |Dc·H − P|² + |Dr·H − Q|², of |P|² + |Q|² (both
 * weighted 2 for the columns that stand for two bins of the full spectrum) and of the
 * undetermined bins (same weights) go to the three per-row outputs. */
__kernel void periodic_division(__global real2 *P, __global const real2 *Q, const int width,
                                const int height, __global const real4 *columns, __global real *misfit,
                                __global real *total, __global int *undetermined)
{
    const int l = get_global_id(0);
    if (l >= height)
        return;
    const int spectrum_width = width / 2 + 1;
    const int signed_l = 2 * l < height ? l : l - height; /* numpy.fft.fftfreq order */
    const real wr = 2 * REAL_PI * (real)signed_l / (real)height;
    const real2 d_row = derivative(wr, l, height);
    const real r_row = smoothing(wr);
    real row_misfit = 0, row_total = 0;
    int row_undetermined = 0;
    for (int k = 0; k < spectrum_width; ++k) {
        const real4 column = columns[k]; /* d(ωc), R(ωc), ωc */
        const real wc = column.w;
        const real2 dc = column.xy * r_row;
        const real2 dr = d_row * column.z;
        const real denominator = magnitude_squared(dc) + magnitude_squared(dr);
        const int determined = denominator >= MIN_GAIN_SQUARED * (wc * wc + wr * wr) && denominator > 0 &&
                               (k != 0 || l != 0);
        const size_t i = (size_t)l * spectrum_width + k;
        const real2 p = P[i], q = Q[i];
        real2 h = (real2)(0, 0);
        if (determined)
            h = (complex_multiply(conjugate(dc), p) + complex_multiply(conjugate(dr), q)) / denominator;
        const real weight = (k == 0 || 2 * k == width) ? 1 : 2;
        row_misfit += weight * (magnitude_squared(complex_multiply(dc, h) - p) +
                                magnitude_squared(complex_multiply(dr, h) - q));
        row_total += weight * (magnitude_squared(p) + magnitude_squared(q));
        row_undetermined += determined ? 0 : (int)weight;
        P[i] = h;
    }
    misfit[l] = row_misfit;
    total[l] = row_total;
    undetermined[l] = row_undetermined;
}

/* Reflect: h = Σ A·C_k(c)·C_l(r) with C_k(c) = cos(πk(c+½)/W). P holds p's coefficients on
 * sin(πk(c+½)/W)·C_l(r) and Q q's on C_k(c)·sin(πl(r+½)/H), both (height, width), 0 where k = 0
 * (P) or l = 0 (Q); P is replaced by A. A column derivative of C_k is −S(ω_k)·sin(…) with
 * d(ω) = i·S(ω), so p = a·A with a = −S(ω_k)·R(ω_l), q = b·A with b = −S(ω_l)·R(ω_k), and the
 * least-squares A = (a·P + b·Q)/(a² + b²). */
__kernel void cosine_division(__global real *P, __global const real *Q, const int width, const int height,
                              __global const real4 *columns, __global real *misfit, __global real *total,
                              __global int *undetermined)
{
    const int l = get_global_id(0);
    if (l >= height)
        return;
    const real wr = REAL_PI * (real)l / (real)height;
    const real s_row = derivative(wr, l, 2 * height).y, r_row = smoothing(wr);
    real row_misfit = 0, row_total = 0;
    int row_undetermined = 0;
    for (int k = 0; k < width; ++k) {
        const real4 column = columns[k]; /* d(ωc) = i·S(ωc), R(ωc), ωc */
        const real wc = column.w;
        const real a = -column.y * r_row;
        const real b = -s_row * column.z;
        const real denominator = a * a + b * b;
        const int determined = denominator >= MIN_GAIN_SQUARED * (wc * wc + wr * wr) && denominator > 0 &&
                               (k != 0 || l != 0);
        const size_t i = (size_t)l * width + k;
        const real p = P[i], q = Q[i];
        const real h = determined ? (a * p + b * q) / denominator : 0;
        row_misfit += (a * h - p) * (a * h - p) + (b * h - q) * (b * h - q);
        row_total += p * p + q * q;
        row_undetermined += !determined;
        P[i] = h;
    }
    misfit[l] = row_misfit;
    total[l] = row_total;
    undetermined[l] = row_undetermined;
}
