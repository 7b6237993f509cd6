/* torus.h — the analytic torus's shared helpers: sin_cos_turns4 (sin and cos of 2π·turns, exact at
 * quarter turns) and the surface formulas of torus.cl's opening comment (docs/conventions.md,
 * "Torus"), four points at a time (torus_from_angles4) or one (torus_from_angles, torus_at).
 * torus.cl's kernels and displacement.cl include it, so one (s, t) gets the same bits in both.
 * `real` (common.h) is float, or double when built with -DREAL_IS_DOUBLE.
 */
#ifndef NORMALTOOLS_TORUS_H
#define NORMALTOOLS_TORUS_H

/* real, real2, real3, real4, REAL_PI */
#include "common.h"

/* The helpers below are always inlined: PoCL otherwise keeps some of them as calls, passing the
 * four-point struct and the component arrays through memory (≈ 30 % of torus_surface's time). */
#define TORUS_INLINE inline __attribute__((always_inline))

/* sin and cos of 2π·turns, four values at a time: the one implementation every kernel here uses
 * (torus_surface, turn_angles' tables for torus_grid, torus_at for displacement.cl), so one (s, t)
 * gets the same bits whichever kernel evaluates it — lanes are independent, so packing does not
 * change a value. Written out rather than sinpi/cospi because those reduce their argument again
 * on every call (PoCL's SLEEF versions cost more than the whole rest of torus_surface), while here
 * one reduction serves both sine and cosine:
 *
 *   q = rint(4x) quarter turns, r = x − q/4 ∈ [−1/8, 1/8]   (exact: q/4 is within 1/8 of x)
 *   sin 2πx, cos 2πx = the rotation by q·π/2 (q mod 4) of (sin 2πr, cos 2πr)
 *
 * with sin 2πr, cos 2πr their Taylor series in r (coefficients (2π)^n/n!, to r^9 / r^10 in float,
 * r^17 / r^16 in double: at |r| = 1/8 the first term left out is below 2^-28 of the result in
 * float, whose precision is 2^-24, and below 2^-58 in double, 2^-53). Quarter turns give r = +0,
 * so sin is ±0 and cos ±1 exactly there and x = 1 repeats x = 0 (q = 4 ≡ 0): the exactness
 * torus.py documents. rint is the rounding-constant trick:
 * 4x + 1.5·2^23 (2^52 in double) lands where the spacing of floats is 1, so the addition rounds
 * 4x to the nearest integer (ties to even, as rint), and that integer sits in the low mantissa bits
 * (q mod 4 = its two lowest bits). Valid for |4x| < 2^22 (2^51), so for |x| < SHIFT_LIMIT; the host
 * builds with -DTORUS_LARGE_TURNS when a parameter reaches it (torus_surface checks its inputs'
 * extent; the grid's and displacement.cl's parameters lie in [0, 1]), and that build takes the rint
 * path for a group with a larger |x|, with x set to 0 from 2^23 (2^52) up, where every value is a
 * whole number of turns. Both paths give the same q and r where both are valid, so the bits of a
 * value depend neither on the build nor on the group it falls into. (A branch for it in every build
 * costs PoCL ≈ 20 % of torus_surface.) */

#ifdef REAL_IS_DOUBLE
typedef long4 quarter4;
#define AS_QUARTER4 as_long4
#define CONVERT_QUARTER4 convert_long4
#define ROUNDING_SHIFT 6755399441055744.0 /* 1.5·2^52 */
#define SHIFT_LIMIT 0x1p49                /* |x| below this: |4x| < 2^51 (torus.py: _FAST_TURNS) */
#define WHOLE_TURNS 0x1p52                /* every double from here up is an integer */
#else
typedef int4 quarter4;
#define AS_QUARTER4 as_int4
#define CONVERT_QUARTER4 convert_int4
#define ROUNDING_SHIFT 12582912.0f /* 1.5·2^23 */
#define SHIFT_LIMIT 0x1p20f /* |x| below this: |4x| < 2^22 (torus.py: _FAST_TURNS) */
#define WHOLE_TURNS 0x1p23f
#endif

TORUS_INLINE void sin_cos_turns4(const real4 turns, real4 *sine, real4 *cosine)
{
    real4 x = turns, quarters;
    quarter4 q;
#ifdef TORUS_LARGE_TURNS
    if (!all(isless(fabs(turns), (real4)SHIFT_LIMIT))) {
        x = select(turns, (real4)0, isgreaterequal(fabs(turns), (real4)WHOLE_TURNS));
        quarters = rint((real)4 * x);
        q = CONVERT_QUARTER4(quarters);
    } else
#endif
    {
        const real4 shifted = (real)4 * x + (real4)ROUNDING_SHIFT;
        quarters = shifted - (real4)ROUNDING_SHIFT;
        q = AS_QUARTER4(shifted);
    }
    const real4 r = x - quarters * (real)0.25;
    const real4 r2 = r * r;
#ifdef REAL_IS_DOUBLE
    const real4 sin_r = r * (6.283185307179586476925 + r2 * (-41.34170224039976023397
        + r2 * (81.60524927607505420340 + r2 * (-76.70585975306138584163 + r2 * (42.05869394489765314499
        + r2 * (-15.09464257682299039183 + r2 * (3.819952584848282127734 + r2 * (-0.7181223017785005122317
        + r2 * 0.1042291622081398411727))))))));
    const real4 cos_r = 1.0 + r2 * (-19.73920880217871723767 + r2 * (64.93939402266829149096
        + r2 * (-85.45681720669372773602 + r2 * (60.24464137187666036272 + r2 * (-26.42625678337439745290
        + r2 * (7.903536371318468804212 + r2 * (-1.714390711088672065422 + r2 * 0.2820059684557912150703)))))));
#else
    const real4 sin_r = r * (6.283185307f + r2 * (-41.34170224f + r2 * (81.60524928f + r2 * (-76.70585975f
        + r2 * 42.05869394f))));
    const real4 cos_r = 1.0f + r2 * (-19.73920880f + r2 * (64.93939402f + r2 * (-85.45681721f
        + r2 * (60.24464137f + r2 * -26.42625678f))));
#endif
    /* Rotate by (q mod 4) quarter turns: odd q swaps sine and cosine, then
     * sin changes sign for q ≡ 2, 3 and cos for q ≡ 1, 2. */
    const quarter4 odd = (q & 1) != 0;
    const real4 a = select(sin_r, cos_r, odd), b = select(cos_r, sin_r, odd);
    *sine = select(a, -a, (q & 2) != 0);
    *cosine = select(b, -b, ((q + 1) & 2) != 0);
}

/* Four torus points, one per lane: each field is the x, y and z components of four points. */
typedef struct {
    real4 position[3], partial_s[3], partial_t[3], normal[3], tangent[3], bitangent[3];
    real4 ring; /* M + N cos 2πt, the distance from the z axis; |P_s| = 2π·ring */
} torus_points4;

/* The torus from sin and cos of 2πs and 2πt, four points at a time: the formulas written once. */
TORUS_INLINE torus_points4 torus_from_angles4(const real4 sin_s, const real4 cos_s, const real4 sin_t,
                                              const real4 cos_t, const real major, const real minor)
{
    torus_points4 p;
    p.ring = major + minor * cos_t;
    const real4 ring_speed = (real)2 * REAL_PI * p.ring, tube_speed = (real)2 * REAL_PI * minor;
    p.tangent[0] = -sin_s;
    p.tangent[1] = cos_s;
    p.tangent[2] = (real4)0;
    p.bitangent[0] = -sin_t * cos_s;
    p.bitangent[1] = -sin_t * sin_s;
    p.bitangent[2] = cos_t;
    p.position[0] = p.ring * cos_s;
    p.position[1] = p.ring * sin_s;
    p.position[2] = minor * sin_t;
    p.normal[0] = cos_s * cos_t;
    p.normal[1] = sin_s * cos_t;
    p.normal[2] = sin_t;
    for (int c = 0; c < 3; ++c) {
        p.partial_s[c] = ring_speed * p.tangent[c];
        p.partial_t[c] = tube_speed * p.bitangent[c];
    }
    return p;
}

/* One point (torus_grid's vertices, displacement.cl): lane 0 of the four-point formulas. */
typedef struct {
    real3 position, partial_s, partial_t, normal, tangent, bitangent;
    real ring;
} torus_point;

TORUS_INLINE torus_point torus_from_angles(const real sin_s, const real cos_s, const real sin_t,
                                           const real cos_t, const real major, const real minor)
{
    const torus_points4 q =
        torus_from_angles4((real4)sin_s, (real4)cos_s, (real4)sin_t, (real4)cos_t, major, minor);
    torus_point p;
#define LANE0(field) (real3)(q.field[0].s0, q.field[1].s0, q.field[2].s0)
    p.position = LANE0(position);
    p.partial_s = LANE0(partial_s);
    p.partial_t = LANE0(partial_t);
    p.normal = LANE0(normal);
    p.tangent = LANE0(tangent);
    p.bitangent = LANE0(bitangent);
#undef LANE0
    p.ring = q.ring.s0;
    return p;
}

TORUS_INLINE torus_point torus_at(const real s, const real t, const real major, const real minor)
{
    real4 sine, cosine;
    sin_cos_turns4((real4)(s, t, s, t), &sine, &cosine);
    return torus_from_angles(sine.s0, cosine.s0, sine.s1, cosine.s1, major, minor);
}

#endif /* NORMALTOOLS_TORUS_H */
