/* torus.cl — the analytic torus of DESIGN.md ("Torus (the sample surface)"), one work-item per point.
 *
 *   P(s,t) = ((M + N cos 2πt) cos 2πs, (M + N cos 2πt) sin 2πs, N sin 2πt)      M > N > 0
 *   P_s    = 2π (M + N cos 2πt) (−sin 2πs, cos 2πs, 0)
 *   P_t    = 2π N (−sin 2πt cos 2πs, −sin 2πt sin 2πs, cos 2πt)
 *            (the lecture notes print ∂y/∂t with cos 2πt: a typo, it is sin 2πt)
 *   N      = (cos 2πs cos 2πt, sin 2πs cos 2πt, sin 2πt) = P_s × P_t / |P_s × P_t|
 *   T      = P_s / |P_s| = (−sin 2πs, cos 2πs, 0)     B = N × T = P_t / |P_t|   (T, B, N right-handed)
 *
 * s and t are in turns. sinpi(2x) and cospi(2x) are exact at quarter turns (cospi(n + 1/2) = +0 and
 * sinpi(n) = ±0 by the OpenCL spec), so N = (0, 0, ±1) exactly on the circles t = 1/4, 3/4, and
 * s = 1 gives the bits of s = 0 (the seam). T and B use their closed forms instead of dividing P_s
 * and P_t by their lengths: the same vectors without a division that M + N cos 2πt = 0 (horn torus)
 * would turn into NaN — the host rejects M <= N before it gets here.
 *
 * `real` (common.h) is float, or double when built with -DREAL_IS_DOUBLE. Arrays of 3-vectors are packed
 * (x0 y0 z0 x1 ...), read and written with vload3/vstore3. Built with -DTORUS_HELPERS_ONLY the
 * file provides only the inline helpers (displacement.cl includes it that way).
 */
#ifndef NORMALTOOLS_TORUS_CL
#define NORMALTOOLS_TORUS_CL

#include "common.h" /* real, real2, real3, real4, REAL_PI */

typedef struct {
    real3 position, partial_s, partial_t, normal, tangent, bitangent;
    real ring; /* M + N cos 2πt, the distance from the z axis; |P_s| = 2π·ring */
} torus_point;

/* The torus from sin and cos of 2πs and 2πt (torus_at; torus_grid passes tabulated ones). */
inline torus_point torus_from_angles(const real sin_s, const real cos_s, const real sin_t, const real cos_t,
                                     const real major, const real minor)
{
    torus_point p;
    p.ring = major + minor * cos_t;
    p.position = (real3)(p.ring * cos_s, p.ring * sin_s, minor * sin_t);
    p.tangent = (real3)(-sin_s, cos_s, (real)0);
    p.bitangent = (real3)(-sin_t * cos_s, -sin_t * sin_s, cos_t);
    p.normal = (real3)(cos_s * cos_t, sin_s * cos_t, sin_t);
    p.partial_s = ((real)2 * REAL_PI * p.ring) * p.tangent;
    p.partial_t = ((real)2 * REAL_PI * minor) * p.bitangent;
    return p;
}

inline torus_point torus_at(const real s, const real t, const real major, const real minor)
{
    return torus_from_angles(sinpi((real)2 * s), cospi((real)2 * s), sinpi((real)2 * t), cospi((real)2 * t),
                             major, minor);
}

#ifndef TORUS_HELPERS_ONLY

/* Every output is written for every point; the caller passes all six buffers. */
__kernel void torus_surface(__global const real *s, __global const real *t, const real major,
                            const real minor, const uint count, __global real *position,
                            __global real *partial_s, __global real *partial_t,
                            __global real *normal, __global real *tangent, __global real *bitangent)
{
    const uint i = get_global_id(0);
    if (i >= count)
        return;
    const torus_point p = torus_at(s[i], t[i], major, minor);
    vstore3(p.position, i, position);
    vstore3(p.partial_s, i, partial_s);
    vstore3(p.partial_t, i, partial_t);
    vstore3(p.normal, i, normal);
    vstore3(p.tangent, i, tangent);
    vstore3(p.bitangent, i, bitangent);
}

/* sin and cos of 2π·turns[k] for k < count, as torus_at computes them: torus_grid's tables. */
__kernel void turn_angles(__global const real *turns, const uint count, __global real *sines,
                          __global real *cosines)
{
    const uint k = get_global_id(0);
    if (k >= count)
        return;
    sines[k] = sinpi((real)2 * turns[k]);
    cosines[k] = cospi((real)2 * turns[k]);
}

/* tessellate_torus's grid, one work-item per vertex (i, j), i = 0..n_s, j = 0..n_t, vertex
 * j·(n_s + 1) + i: evaluated at s[i % n_s], t[j % n_t] (the host's i/n_s and j/n_t) through
 * their sines and cosines tabulated by turn_angles, so the seam duplicates get the bits of the
 * vertices they duplicate and every point the bits of torus_surface's (the same sinpi, cospi and
 * torus_from_angles). Writes position, normal and tangent (tangent_sign·T, w). */
__kernel void torus_grid(__global const real *sin_s, __global const real *cos_s,
                         __global const real *sin_t, __global const real *cos_t, const real major,
                         const real minor, const uint n_s, const uint n_t, const real tangent_sign,
                         const real handedness, __global real *position, __global real *normal,
                         __global real *tangent)
{
    const uint i = get_global_id(0), j = get_global_id(1);
    if (i > n_s || j > n_t)
        return;
    const uint v = j * (n_s + 1) + i;
    const uint a = i % n_s, b = j % n_t;
    const torus_point p = torus_from_angles(sin_s[a], cos_s[a], sin_t[b], cos_t[b], major, minor);
    vstore3(p.position, v, position);
    vstore3(p.normal, v, normal);
    vstore4((real4)(tangent_sign * p.tangent, handedness), v, tangent);
}

/* torus_grid_indices: quad q = j·n_s + i → triangles 2q, 2q + 1 (see torus.py). */
__kernel void torus_grid_indices(const uint n_s, const uint n_t, __global int *triangles)
{
    const uint i = get_global_id(0), j = get_global_id(1);
    if (i >= n_s || j >= n_t)
        return;
    const int width = (int)n_s + 1;
    const int v00 = (int)j * width + (int)i;
    const uint q = j * n_s + i;
    vstore3((int3)(v00, v00 + 1, v00 + width + 1), 2 * q, triangles);
    vstore3((int3)(v00, v00 + width + 1, v00 + width), 2 * q + 1, triangles);
}

#endif /* TORUS_HELPERS_ONLY */
#endif /* NORMALTOOLS_TORUS_CL */
