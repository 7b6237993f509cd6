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

#endif
