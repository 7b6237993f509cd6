/* frames.h — the rules every tangent-frame kernel shares, the OpenCL C twin of
 * normaltools/frame_rules.py (whose values these must equal): the tolerances that decide a frame
 * has failed, the per-vertex FrameStatus flags and the fallback basis a failed frame gets (the
 * first vector of Duff et al. 2017's orthonormal basis). frames.cl and displacement.cl include it.
 * `real` (common.h) is float, or double with -DREAL_IS_DOUBLE.
 */
#ifndef NORMALTOOLS_FRAMES_H
#define NORMALTOOLS_FRAMES_H

/* real, real2, real3, real4, REAL_PI */
#include "common.h"

/* A uv determinant this small relative to its two products leaves T and B undetermined. */
#define DETERMINANT_TOLERANCE ((real)9.5367431640625e-07) /* 2^-20 */
/* A tangent (or up × N) this short relative to its inputs has no reliable direction. */
#define PARALLEL_TOLERANCE ((real)1e-3)

#define STATUS_NO_CONTRIBUTION 1
#define STATUS_TANGENT_PARALLEL 2
#define STATUS_MIRRORED_UV 4
#define STATUS_UP_PARALLEL 8

/* Duff et al. 2017: b1, b2 with (b1, b2, n) right-handed orthonormal, branch-free. copysign, not
 * sign(): sign(0) = 0 would divide by zero for n_z = 0. Only b1 is needed (w = +1, B = n × b1). */
inline real3 duff_first_vector(const real3 n)
{
    const real sign = copysign((real)1, n.z);
    const real a = (real)-1 / (sign + n.z);
    const real b = n.x * n.y * a;
    return (real3)((real)1 + sign * n.x * n.x * a, sign * b, -sign * n.x);
}

#endif /* NORMALTOOLS_FRAMES_H */
