/* common.h — helpers shared by every normaltools kernel (included with -I by the runtime).
 *
 * Conventions (docs/conventions.md): images are row-major, row 0 = top; OpenCL dimension 0 (x) is the
 * column and dimension 1 (y) the row. Normals are range-compressed as rgb = n*0.5 + 0.5.
 * Integer storage rounds to nearest with ties to even — the D3D/GL float-to-UNORM rule and
 * NumPy's rint — so the flat normal 0 -> 127.5 -> 128 and (0,0,1) encodes as (128, 128, 255).
 * RANGE_COMPRESS / RANGE_EXPAND are macros that apply to scalars and vectors alike. The
 * UNORM*_FROM_UNIT and UNIT_FROM_UNORM* macros are written for scalars (convert_uchar_sat_rte,
 * convert_float); the vector hot paths round with the 2^23 trick instead, which PoCL runs faster
 * than convert_*_sat_rte (see height.cl).
 *
 * Also here, written once for every kernel: wrap_index (repeat addressing of a texel index) and
 * unit_or / unit_or_flat (a vector made unit length, or a fallback where it has no direction).
 */
#ifndef NORMALTOOLS_COMMON_H
#define NORMALTOOLS_COMMON_H

/* [-1, 1] <-> [0, 1]. The multiply by 0.5 is exact, so fused or not the result is one rounding. */
#define RANGE_COMPRESS(v) ((v) * 0.5f + 0.5f)
#define RANGE_EXPAND(c) ((c) * 2.0f - 1.0f)

/* unorm quantization of a value in [0, 1]: multiply, round to nearest even, saturate.
 * The scale is applied to the compressed value (not folded into 127.5*n + 127.5) so that
 * kernel and NumPy reference round the same float32 products. */
#define UNORM8_FROM_UNIT(c) convert_uchar_sat_rte((c) * 255.0f)
#define UNORM16_FROM_UNIT(c) convert_ushort_sat_rte((c) * 65535.0f)
#define UNIT_FROM_UNORM8(q) (convert_float(q) / 255.0f)
#define UNIT_FROM_UNORM16(q) (convert_float(q) / 65535.0f)

/* `real`: float, or double when the host builds with -DREAL_IS_DOUBLE (it does so only for
 * float64 input on a device with cl_khr_fp64; see runtime.real_type). */
#ifdef REAL_IS_DOUBLE
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
typedef double real;
typedef double2 real2;
typedef double3 real3;
typedef double4 real4;
#define REAL_PI M_PI
#else
typedef float real;
typedef float2 real2;
typedef float3 real3;
typedef float4 real4;
#define REAL_PI M_PI_F
#endif

/* ---- border addressing ------------------------------------------------------------------------
 * Repeat (wrap) addressing: i modulo n, in [0, n) for every i, negative ones too (C's % keeps the
 * dividend's sign, so a negative remainder is moved up by n). The long form serves indices taken
 * from unbounded texture coordinates, which can leave int's range. */
inline int wrap_index(int i, int n)
{
    const int r = i % n;
    return r < 0 ? r + n : r;
}

inline long wrap_index_long(long i, long n)
{
    const long r = i % n;
    return r < 0 ? r + n : r;
}

/* ---- directions -------------------------------------------------------------------------------
 * The flat tangent-space normal, what a vector with no direction becomes. */
#define FLAT_NORMAL ((float3)(0.0f, 0.0f, 1.0f))

/* unit_or_flat's threshold: a vector this short has no direction. Normals arrive near unit
 * length, so this is round-off of cancelling components (1e-6 is ≈ 8 float32 ulps of 1), far
 * below the shortest vector an integer code decodes to (≈ 2.6e-5 at 16 bits). The references use
 * the same value (normaltools/reference/blend.py MIN_LENGTH, reference/curvature.py). */
#define UNIT_OR_FLAT_MIN_LENGTH 1e-6f

/* v / |v| where |v| = sqrt(dot(v, v)) exceeds min_length, else fallback; *had_direction says
 * which (a NaN length has none). The kernels that make vectors unit length this way share it
 * (blend, curvature, bake); where a kernel measures the length otherwise (length(), a sum of
 * squares written out, a per-component test) it keeps its own rule, since that moves bits. */
inline float3 unit_or(float3 v, float min_length, float3 fallback, int *had_direction)
{
    const float length = sqrt(dot(v, v));
    *had_direction = length > min_length;
    return *had_direction ? v / length : fallback;
}

/* v made unit length, or (0, 0, 1) where |v| <= UNIT_OR_FLAT_MIN_LENGTH. */
inline float3 unit_or_flat(float3 v)
{
    int had_direction;
    return unit_or(v, UNIT_OR_FLAT_MIN_LENGTH, FLAT_NORMAL, &had_direction);
}

#endif
