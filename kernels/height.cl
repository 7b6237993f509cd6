/* height.cl — height field → tangent-space normal map (docs/conventions.md, "Height → normal").
 *
 *   n = normalize(sx · ∂h/∂col, sy · ∂h/∂row, 1)
 *
 * The host folds everything that is a scalar into sx and sy: the strength, the integer-to-[0, 1]
 * scale (1/255, 1/65535), the sign of invert_height and of the Y convention (OpenGL: n.x = −s·∂h/∂col,
 * n.y = +s·∂h/∂row; DirectX negates n.y). This file owns the filter taps and their normalization:
 * every filter is a separable pair (derivative taps D along the axis, smoothing taps S across it)
 * scaled to unit ramp gain, so h = column gives ∂h/∂col = 1 whatever the filter.
 *
 * Borders are not computed here: the host passes index tables, row_table[r + R + j] = buffer row of
 * output row r shifted by j, and col_table[c + R] = column of c (c from −R to W + VECTOR_WIDTH + R),
 * built from the border rule (wrap, clamp, mirror, reflect). A band of rows can therefore be any
 * subset of the image, which is how the host tiles images too large for one buffer.
 *
 * Layout of the work: one work item computes a strip of VECTOR_WIDTH adjacent columns for
 * ROWS_PER_ITEM consecutive rows, with float vectors holding the strip, and slides a window of
 * 2R+1 rows down it so that each input row is loaded once per strip (at the 2R+1 column shifts the
 * taps read). Strips away from the left and right edges load with unaligned vloads (no index
 * arithmetic, no modulo); only the first and last strips gather through col_table, and the two
 * cases are separate specializations of one inline function so the fast loop has no branch.
 *
 * Measured on PoCL 3.0 (2 cores; PoCL compiles for this CPU as "rocketlake"): rint + convert_int
 * + shifts for the unorm packing cost ≈ 40% of the kernel; adding 2^23 instead rounds in one
 * float add (below), which brought the RGBA8 kernel from ≈ 4.4× to ≈ 2.9× the time of a copy of
 * the same bytes. Removing rsqrt altogether would save only ≈ 10% here.
 *
 * Build options:
 *   FILTER_RADIUS, FILTER_DERIVATIVE, FILTER_DIFFERENCES, FILTER_WEIGHTS, FILTER_AHEAD, FILTER_BEHIND,
 *   FILTER_DERIVATIVE_DIVISOR, FILTER_SMOOTHING, FILTER_SMOOTHING_DIVISOR: the filter, from its row
 *                   of normaltools/height_filters.py (a build without them is an #error)
 *   HEIGHT_T        float | uchar | ushort (the input element type; the host folds its scale)
 *   OUTPUT_FLOAT3   (H, W, 3) float32 unit normals, or
 *   OUTPUT_UNORM8 / OUTPUT_UNORM16 with CHANNELS 3 or 4 (alpha = max): rgb = n·0.5 + 0.5 quantized
 *   VECTOR_WIDTH    8 or 16;  ROWS_PER_ITEM  rows per work item
 *   MAX_SLOPE_SQUARED  slopes at or beyond its square root (or NaN) raise the `nonfinite` flag
 */
#include "common.h"

/* The filter comes from normaltools/height_filters.py (one row per filter, turned into these
 * defines by HeightFilter.kernel_defines): D the derivative's integer taps at offsets −R..R, the
 * same derivative as FILTER_DIFFERENCES differences WEIGHTS[i]·(h[+AHEAD[i]] − h[−BEHIND[i]]),
 * S the smoothing taps across it (also at offsets −R..R, zero-padded), and NORM the product of the two divisors (unit ramp gain). */
#if !defined(FILTER_RADIUS) || !defined(FILTER_DERIVATIVE) || !defined(FILTER_DIFFERENCES) || \
    !defined(FILTER_SMOOTHING) || !defined(FILTER_DERIVATIVE_DIVISOR) || !defined(FILTER_SMOOTHING_DIVISOR)
#error "define a filter's taps (normaltools/height_filters.py, HeightFilter.kernel_defines)"
#endif
#if FILTER_RADIUS < 1 || FILTER_RADIUS > 2
#error "FILTER_RADIUS must be 1 or 2 (derivative() reads five taps at most)"
#endif
#define R FILTER_RADIUS
#define NORM ((float)(FILTER_DERIVATIVE_DIVISOR * FILTER_SMOOTHING_DIVISOR))
__constant float D[2 * R + 1] = {FILTER_DERIVATIVE};
__constant float WEIGHTS[FILTER_DIFFERENCES] = {FILTER_WEIGHTS};
__constant int AHEAD[FILTER_DIFFERENCES] = {FILTER_AHEAD};
__constant int BEHIND[FILTER_DIFFERENCES] = {FILTER_BEHIND};
__constant float S[2 * R + 1] = {FILTER_SMOOTHING};

#define TAPS (2 * R + 1)

#if VECTOR_WIDTH == 8
#define floatV float8
#define intV int8
#define uintV uint8
#define VLOAD vload8
#define VSTORE vstore8
#define CONVERT_FLOATV convert_float8
#define as_uintV as_uint8
#elif VECTOR_WIDTH == 16
#define floatV float16
#define intV int16
#define uintV uint16
#define VLOAD vload16
#define VSTORE vstore16
#define CONVERT_FLOATV convert_float16
#define as_uintV as_uint16
#else
#error "VECTOR_WIDTH must be 8 or 16"
#endif

/* VECTOR_WIDTH heights from a row starting at column x: the fast, unaligned vector load. */
inline floatV load_direct(__global const HEIGHT_T *row, int x)
{
    return CONVERT_FLOATV(VLOAD(0, row + x));
}

/* The same through the column table, for strips that touch the left or right edge. */
inline floatV load_gathered(__global const HEIGHT_T *row, __global const int *col_table, int x)
{
    float lanes[VECTOR_WIDTH];
    for (int lane = 0; lane < VECTOR_WIDTH; ++lane)
        lanes[lane] = (float)row[col_table[x + lane + R]];
    return VLOAD(0, lanes);
}

/* Row `table_row` of the row table (output row + j), at the column shifts the taps read. */
inline void load_row(floatV *shifted, __global const HEIGHT_T *height, __global const int *row_table,
                     __global const int *col_table, int width, int table_row, int x0, bool interior)
{
    __global const HEIGHT_T *row = height + (size_t)row_table[table_row] * width;
    for (int k = 0; k < TAPS; ++k) {
        if (D[k] == 0.0f && S[k] == 0.0f)
            continue;          /* a shift no tap reads (forward, central) */
        shifted[k] = interior ? load_direct(row, x0 + k - R) : load_gathered(row, col_table, x0 + k - R);
    }
}

#if !defined(OUTPUT_FLOAT3)
#if defined(OUTPUT_UNORM8)
#define QMAX 255.0f
#define QMASK 0xffu
#else
#define QMAX 65535.0f
#define QMASK 0xffffu
#endif
/* unorm code of a normal component: clamp(c·QMAX) rounded to nearest, ties to even.
 * For 0 ≤ x ≤ 2^23 the float sum x + 2^23 has an ulp of exactly 1, so the addition itself rounds
 * x to an integer (in the default round-to-nearest-even mode) and leaves it in the low mantissa
 * bits: the same result as convert_uint_sat_rte, in one add and one mask. */
inline uintV quantize(floatV component)
{
    const floatV scaled = clamp(RANGE_COMPRESS(component) * QMAX, 0.0f, QMAX);
    return as_uintV(scaled + 8388608.0f) & QMASK;
}
#endif

/* Store one row of the strip: `lanes` ≤ VECTOR_WIDTH pixels starting at pixel `first`. */
inline void store_pixels(__global void *output, size_t first, int lanes, floatV nx, floatV ny, floatV nz)
{
#if defined(OUTPUT_FLOAT3)
    /* Interleave x y z in private memory, then three full-width stores: ≈ 1.7× faster on PoCL
     * than a vstore3 per pixel. */
    __global float *out = (__global float *)output + 3 * first;
    float px[VECTOR_WIDTH], py[VECTOR_WIDTH], pz[VECTOR_WIDTH], xyz[3 * VECTOR_WIDTH];
    VSTORE(nx, 0, px); VSTORE(ny, 0, py); VSTORE(nz, 0, pz);
    for (int lane = 0; lane < VECTOR_WIDTH; ++lane) {
        xyz[3 * lane] = px[lane];
        xyz[3 * lane + 1] = py[lane];
        xyz[3 * lane + 2] = pz[lane];
    }
    if (lanes == VECTOR_WIDTH) {
        for (int k = 0; k < 3; ++k)
            VSTORE(VLOAD(k, xyz), k, out);
    } else {
        for (int k = 0; k < 3 * lanes; ++k)
            out[k] = xyz[k];
    }
#else
    const uintV qx = quantize(nx), qy = quantize(ny), qz = quantize(nz);
#if defined(OUTPUT_UNORM8) && CHANNELS == 4
    /* Little-endian RGBA8 words: one 32-bit store per pixel. */
    const uintV packed = qx | (qy << 8) | (qz << 16) | (uintV)(0xff000000u);
    __global uint *out = (__global uint *)output + first;
    if (lanes == VECTOR_WIDTH) {
        VSTORE(packed, 0, out);
    } else {
        uint p[VECTOR_WIDTH];
        VSTORE(packed, 0, p);
        for (int lane = 0; lane < lanes; ++lane)
            out[lane] = p[lane];
    }
#else
#if defined(OUTPUT_UNORM8)
    typedef uchar store_t;
#else
    typedef ushort store_t;
#endif
    __global store_t *out = (__global store_t *)output + CHANNELS * first;
    uint px[VECTOR_WIDTH], py[VECTOR_WIDTH], pz[VECTOR_WIDTH];
    VSTORE(qx, 0, px); VSTORE(qy, 0, py); VSTORE(qz, 0, pz);
    for (int lane = 0; lane < lanes; ++lane) {
        out[CHANNELS * lane + 0] = (store_t)px[lane];
        out[CHANNELS * lane + 1] = (store_t)py[lane];
        out[CHANNELS * lane + 2] = (store_t)pz[lane];
#if CHANNELS == 4
        out[CHANNELS * lane + 3] = (store_t)QMAX;
#endif
    }
#endif
#endif
}

/* Σ D[k]·h[k] over the taps h[0..TAPS−1] (given as first three and last two; R ≤ 2), written as
 * the filter's differences Σ WEIGHTS[i]·(h[R + AHEAD[i]] − h[R − BEHIND[i]]): forward is
 * h[2] − h[1], the antisymmetric ones pair mirrored taps. The loop and the tap choice fold at
 * compile time (constant tables, constant bounds). */
#define TAP(i) ((i) == 0 ? h0 : (i) == 1 ? h1 : (i) == 2 ? h2 : (i) == TAPS - 2 ? h_second_last : h_last)
inline floatV derivative(floatV h0, floatV h1, floatV h2, floatV h_second_last, floatV h_last)
{
    floatV sum = WEIGHTS[0] * (TAP(R + AHEAD[0]) - TAP(R - BEHIND[0]));
    for (int i = 1; i < FILTER_DIFFERENCES; ++i)
        sum += WEIGHTS[i] * (TAP(R + AHEAD[i]) - TAP(R - BEHIND[i]));
    return sum;
}
#undef TAP

/* One strip: `interior` is a constant at both call sites, so each gets its own loop. */
inline void strip(__global const HEIGHT_T *height, __global const int *row_table,
                  __global const int *col_table, int width, int x0, int r_begin, int r_end,
                  float scale_x, float scale_y, __global void *output, __global int *nonfinite,
                  bool interior)
{
    intV bad = 0;
    /* win[j][k]: row (r − R + j) of the strip shifted by (k − R) columns. Each step drops the
     * top row and loads one new row. */
    floatV win[TAPS][TAPS];
    for (int j = 1; j < TAPS; ++j)
        load_row(win[j], height, row_table, col_table, width, r_begin + j - 1, x0, interior);
    const int lanes = min(VECTOR_WIDTH, width - x0);
    for (int r = r_begin; r < r_end; ++r) {
        for (int j = 0; j + 1 < TAPS; ++j)
            for (int k = 0; k < TAPS; ++k)
                win[j][k] = win[j + 1][k];
        load_row(win[TAPS - 1], height, row_table, col_table, width, r + TAPS - 1, x0, interior);

        /* Separable: derivative D along the axis, smoothing S across it. The derivative is a
         * sum of differences of mirrored taps, so a flat field gives exactly 0 (a sum of signed
         * products would leave rounding residue). Zero taps vanish at compile time: D and S are
         * constants and the loops have constant bounds. */
        floatV d_col = 0.0f, d_row = 0.0f;
        for (int j = 0; j < TAPS; ++j) {
            if (S[j] != 0.0f)
                d_col += S[j] * derivative(win[j][0], win[j][1], win[j][2], win[j][TAPS - 2], win[j][TAPS - 1]);
        }
        for (int k = 0; k < TAPS; ++k) {
            if (S[k] != 0.0f)
                d_row += S[k] * derivative(win[0][k], win[1][k], win[2][k], win[TAPS - 2][k], win[TAPS - 1][k]);
        }
        const floatV nx = scale_x * d_col;
        const floatV ny = scale_y * d_row;
        const floatV slope2 = nx * nx + ny * ny;
        bad |= !isless(slope2, MAX_SLOPE_SQUARED);  /* NaN, or steeper than the host allows */
        const floatV inv_length = rsqrt(slope2 + 1.0f);
        store_pixels(output, (size_t)r * width + x0, lanes, nx * inv_length, ny * inv_length, inv_length);
    }
    if (any(bad))
        atomic_or(nonfinite, 1);
}

__kernel void height_to_normal(
    __global const HEIGHT_T *height,   /* band buffer, rows of `width` elements */
    __global const int *row_table,     /* band_rows + 2R entries */
    __global const int *col_table,     /* width + VECTOR_WIDTH + 2R entries */
    const int width,
    const int band_rows,
    const float sx,
    const float sy,
    __global void *output,             /* rows of `width` pixels for this band */
    __global int *nonfinite)           /* set to 1 where any slope is NaN or infinite */
{
    const int x0 = get_global_id(0) * VECTOR_WIDTH;
    const int r_begin = get_global_id(1) * ROWS_PER_ITEM;
    const int r_end = min(r_begin + ROWS_PER_ITEM, band_rows);
    const float scale_x = sx * (1.0f / NORM);
    const float scale_y = sy * (1.0f / NORM);
    if (x0 >= R && x0 + VECTOR_WIDTH + R <= width)
        strip(height, row_table, col_table, width, x0, r_begin, r_end, scale_x, scale_y, output, nonfinite, true);
    else
        strip(height, row_table, col_table, width, x0, r_begin, r_end, scale_x, scale_y, output, nonfinite, false);
}
