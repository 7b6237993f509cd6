/* torus.cl — the analytic torus of docs/conventions.md ("Torus").
 *
 *   P(s,t) = ((M + N cos 2πt) cos 2πs, (M + N cos 2πt) sin 2πs, N sin 2πt)      M > N > 0
 *   P_s    = 2π (M + N cos 2πt) (−sin 2πs, cos 2πs, 0)
 *   P_t    = 2π N (−sin 2πt cos 2πs, −sin 2πt sin 2πs, cos 2πt)
 *            (the lecture notes print ∂y/∂t with cos 2πt: a typo, it is sin 2πt)
 *   N      = (cos 2πs cos 2πt, sin 2πs cos 2πt, sin 2πt) = P_s × P_t / |P_s × P_t|
 *   T      = P_s / |P_s| = (−sin 2πs, cos 2πs, 0)     B = N × T = P_t / |P_t|   (T, B, N right-handed)
 *
 * s and t are in turns. sin_cos_turns4 (torus.h) is exact at quarter turns, so N = (0, 0, ±1)
 * exactly on the circles t = 1/4, 3/4, and s = 1 gives the bits of s = 0 (the seam). T and B use
 * their closed forms instead of dividing P_s and P_t by their lengths: the same vectors without a
 * division that M + N cos 2πt = 0 (horn torus) would turn into NaN — the host rejects M <= N
 * before it gets here.
 *
 * `real` (common.h) is float, or double when built with -DREAL_IS_DOUBLE. Arrays of 3-vectors are packed
 * (x0 y0 z0 x1 ...); torus_surface writes them four points per work-item (store_points4), the
 * grid kernels one vertex per work-item with vstore3. sin_cos_turns4 and the formulas are in
 * torus.h, which displacement.cl includes too.
 */
#include "torus.h"

/* Points 4g .. 4g + 3 of (x, y, z) into a packed (count, 3) array: three 4-vector stores
 * (x0 y0 z0 x1 | y1 z1 x2 y2 | z2 x3 y3 z3) for a whole group, which PoCL runs about twice as fast
 * as four vstore3; the last, partial group point by point. (Lanes are named, not indexed: a
 * private array to index them doubles the kernel's time on PoCL.) */
TORUS_INLINE void store_points4(const real4 *xyz, const uint g, const uint points, __global real *out)
{
    const real4 x = xyz[0], y = xyz[1], z = xyz[2];
    if (points == 4) {
        vstore4((real4)(x.s0, y.s0, z.s0, x.s1), 3 * g, out);
        vstore4((real4)(y.s1, z.s1, x.s2, y.s2), 3 * g + 1, out);
        vstore4((real4)(z.s2, x.s3, y.s3, z.s3), 3 * g + 2, out);
        return;
    }
    vstore3((real3)(x.s0, y.s0, z.s0), 4 * g, out);
    if (points > 1)
        vstore3((real3)(x.s1, y.s1, z.s1), 4 * g + 1, out);
    if (points > 2)
        vstore3((real3)(x.s2, y.s2, z.s2), 4 * g + 2, out);
}

/* turns[4g .. 4g + points − 1] as a 4-vector, the last value repeated in the unused lanes. */
TORUS_INLINE real4 load_tail4(__global const real *turns, const uint g, const uint points)
{
    const uint k = 4 * g, last = k + points - 1;
    return (real4)(turns[k], turns[min(k + 1, last)], turns[min(k + 2, last)], turns[min(k + 3, last)]);
}

/* Points 4g .. 4g + points − 1 from their parameters (points = 4 but in the last group). */
TORUS_INLINE void torus_surface_group(const real4 s, const real4 t, const real major, const real minor,
                                      const uint g, const uint points, __global real *position,
                                      __global real *partial_s, __global real *partial_t,
                                      __global real *normal, __global real *tangent,
                                      __global real *bitangent)
{
    real4 sin_s, cos_s, sin_t, cos_t;
    sin_cos_turns4(s, &sin_s, &cos_s);
    sin_cos_turns4(t, &sin_t, &cos_t);
    const torus_points4 p = torus_from_angles4(sin_s, cos_s, sin_t, cos_t, major, minor);
    store_points4(p.position, g, points, position);
    store_points4(p.partial_s, g, points, partial_s);
    store_points4(p.partial_t, g, points, partial_t);
    store_points4(p.normal, g, points, normal);
    store_points4(p.tangent, g, points, tangent);
    store_points4(p.bitangent, g, points, bitangent);
}

/* Four points per work-item (global size ceil(count / 4)): sine and cosine four lanes wide and
 * whole-vector stores. A whole group and the last, partial one are separate calls of
 * torus_surface_group, so the whole groups' code, with points = 4 known, has no tail tests in it.
 * Every output is written for every point; the caller passes all six. */
__kernel void torus_surface(__global const real *s, __global const real *t, const real major,
                            const real minor, const uint count, __global real *position,
                            __global real *partial_s, __global real *partial_t,
                            __global real *normal, __global real *tangent, __global real *bitangent)
{
    const uint g = get_global_id(0);
    if (4 * g + 4 <= count)
        torus_surface_group(vload4(g, s), vload4(g, t), major, minor, g, 4, position, partial_s,
                            partial_t, normal, tangent, bitangent);
    else if (4 * g < count)
        torus_surface_group(load_tail4(s, g, count - 4 * g), load_tail4(t, g, count - 4 * g), major,
                            minor, g, count - 4 * g, position, partial_s, partial_t, normal, tangent,
                            bitangent);
}

/* sin and cos of 2π·turns[k] for k < count, four per work-item (global size ceil(count / 4)),
 * the same sin_cos_turns4 as torus_surface: torus_grid's tables. */
__kernel void turn_angles(__global const real *turns, const uint count, __global real *sines,
                          __global real *cosines)
{
    const uint g = get_global_id(0);
    if (4 * g >= count)
        return;
    real4 sine, cosine;
    if (4 * g + 4 <= count) {
        sin_cos_turns4(vload4(g, turns), &sine, &cosine);
        vstore4(sine, g, sines);
        vstore4(cosine, g, cosines);
        return;
    }
    const uint k = 4 * g, points = count - k;
    sin_cos_turns4(load_tail4(turns, g, points), &sine, &cosine);
    sines[k] = sine.s0;
    cosines[k] = cosine.s0;
    if (points > 1) {
        sines[k + 1] = sine.s1;
        cosines[k + 1] = cosine.s1;
    }
    if (points > 2) {
        sines[k + 2] = sine.s2;
        cosines[k + 2] = cosine.s2;
    }
}

/* tessellate_torus's grid, one work-item per vertex (i, j), i = 0..n_s, j = 0..n_t, vertex
 * j·(n_s + 1) + i: evaluated at s[i % n_s], t[j % n_t] (the host's i/n_s and j/n_t) through
 * their sines and cosines tabulated by turn_angles, so the seam duplicates get the bits of the
 * vertices they duplicate and every point the bits of torus_surface's (the same sin_cos_turns4 and
 * torus_from_angles4). Writes position, normal and tangent (tangent_sign·T, w). */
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
