/* integrate.cl — the per-texel step of normal → height: slopes (docs/conventions.md,
 * "Normal → height").
 *
 *   p = ∂h/∂col = −n.x / (s·n.z),   q = ∂h/∂row = +n.y / (s·n.z)   (OpenGL; Y_SIGN = −1: DirectX)
 *
 * with s the strength in texels. A texel with n.z ≤ MIN_Z·|n| (beyond 89.94°, or zero length)
 * has no finite slope: p = q = 0 there and its flag in `invalid` is set. The FFT and the
 * spectral division run on the host (scipy.fft); this kernel writes the float64 slope planes
 * they read when the device has doubles, float otherwise (REAL_IS_DOUBLE, common.h).
 *
 * Build options: SLOPES_ONLY (the slopes kernel alone), or the divisions' filter —
 * FILTER_IDEAL, or FILTER_RADIUS, FILTER_DIFFERENCES, FILTER_WEIGHTS, FILTER_AHEAD, FILTER_BEHIND,
 * FILTER_DERIVATIVE_DIVISOR, FILTER_SMOOTHING, FILTER_SMOOTHING_DIVISOR from its row of
 * normaltools/height_filters.py — and MIN_GAIN_SQUARED.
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
 * The frequency responses are evaluated in closed form from the filter's taps, which come from
 * its row of normaltools/height_filters.py as defines (HeightFilter.kernel_defines): along an
 * axis the derivative Σ w·(h[c + ahead] − h[c − behind]) / divisor responds
 * d(ω) = Σ w·(e^{i·ahead·ω} − e^{−i·behind·ω}) / divisor — a difference h[c+j] − h[c−j] gives
 * 2i·sin(jω), the forward difference e^{iω} − 1 — and FILTER_IDEAL's derivative iω (0 at an even
 * length's Nyquist bin); the smoothing across it R(ω) = (s_0 + 2 Σ_j s_j cos(jω)) / Σ s. So
 * Dc = d(ωc)·R(ωr) and Dr = d(ωr)·R(ωc). A frequency is determined where
 * |Dc|² + |Dr|² ≥ MIN_GAIN_SQUARED·(ωc² + ωr²) (and > 0), the mean never.
 * The reference measures the responses instead (DFT of the filter applied to an impulse).
 * A build without a filter is an error, never a silent fallback to the ideal derivative; the
 * slopes' own build (SLOPES_ONLY) leaves this part out.
 */
#if !defined(SLOPES_ONLY)
#if defined(FILTER_IDEAL)
#elif defined(FILTER_RADIUS) && defined(FILTER_DIFFERENCES) && defined(FILTER_DERIVATIVE_DIVISOR) && \
    defined(FILTER_SMOOTHING) && defined(FILTER_SMOOTHING_DIVISOR)
__constant real WEIGHTS[FILTER_DIFFERENCES] = {FILTER_WEIGHTS};
__constant int AHEAD[FILTER_DIFFERENCES] = {FILTER_AHEAD};
__constant int BEHIND[FILTER_DIFFERENCES] = {FILTER_BEHIND};
__constant real SMOOTHING[2 * FILTER_RADIUS + 1] = {FILTER_SMOOTHING}; /* offsets −R..R */
#else
#error "define FILTER_IDEAL or a filter's taps (normaltools/height_filters.py, HeightFilter.kernel_defines)"
#endif
#ifndef MIN_GAIN_SQUARED
#define MIN_GAIN_SQUARED 1e-6
#endif

/* d(ω) as (real, imaginary); `index` of `n` bins tells the ideal derivative's Nyquist bin */
inline real2 derivative_response(real w, int index, int n)
{
#if defined(FILTER_IDEAL)
    return (real2)(0, 2 * index == n ? (real)0 : w);
#else
    /* Each form calls only the sines and cosines it needs: a compiler may merge a sin and a cos
     * of one argument into a sincos, whose last bit can differ from sin's alone. */
    real re = 0, im = 0;
    for (int i = 0; i < FILTER_DIFFERENCES; ++i) {
        const real ahead = AHEAD[i] * w, behind = BEHIND[i] * w;
        if (AHEAD[i] == BEHIND[i]) {           /* h[c+j] − h[c−j]: 2i·sin(jω) */
            im += 2 * WEIGHTS[i] * sin(ahead);
        } else if (BEHIND[i] == 0) {           /* h[c+j] − h[c]: e^{ijω} − 1 */
            re += WEIGHTS[i] * (cos(ahead) - 1);
            im += WEIGHTS[i] * sin(ahead);
        } else {
            re += WEIGHTS[i] * (cos(ahead) - cos(behind));
            im += WEIGHTS[i] * (sin(ahead) + sin(behind));
        }
    }
    const real2 sum = (real2)(re, im);
    return sum / (real)FILTER_DERIVATIVE_DIVISOR;
#endif
}

inline real smoothing_response(real w)
{
#if defined(FILTER_IDEAL)
    return 1;
#else
    real sum = SMOOTHING[FILTER_RADIUS];
    for (int j = 1; j <= FILTER_RADIUS; ++j) {
        if (SMOOTHING[FILTER_RADIUS + j] != 0)
            sum += 2 * SMOOTHING[FILTER_RADIUS + j] * cos(j * w);
    }
    return sum / (real)FILTER_SMOOTHING_DIVISOR;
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
    const real2 d = derivative_response(w, k, n);
    table[k] = (real4)(d.x, d.y, smoothing_response(w), w);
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
    const real2 d_row = derivative_response(wr, l, height);
    const real r_row = smoothing_response(wr);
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
    const real s_row = derivative_response(wr, l, 2 * height).y, r_row = smoothing_response(wr);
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
#endif /* !SLOPES_ONLY */
