/* mikktspace.cl — the per-triangle and per-corner arithmetic of MikkTSpace (docs/conventions.md, "Tangent
 * basis: MikkTSpace"; the NumPy reference and the description of every step are in
 * normaltools/reference/mikktspace.py). The welding, neighbours and groups are exact integer
 * work done on the host; these kernels do the floating-point part, in float32 as the original:
 *
 *   triangle_terms, one work-item per triangle: A = t21x·t31y − t21y·t31x,
 *     Os = t31y·d1 − t21y·d2, Ot = −t31x·d1 + t21x·d2; preserving = A > 0; where |A| > FLT_MIN,
 *     Os ← (±1/|Os|)·Os if |Os| > FLT_MIN (the sign of A), and the triangle contributes iff
 *     |Os|/|A| and |Ot|/|A| both exceed FLT_MIN. Output: Os (packed 3-vectors), flags
 *     (bit 0 preserving, bit 1 contributes).
 *   corner_terms, one work-item per corner of a contributing triangle (others write zero): the
 *     projection of Os on the corner's normal plane, normalized if not zero, times the corner's
 *     angle: acos(clamp(v1·v2)) with v1, v2 the two edges from the corner projected on the plane
 *     and normalized (if not zero).
 *   finish_groups, one work-item per corner: the group's sum (gathered on the host) normalized
 *     where one component exceeds FLT_MIN; zero stays zero (flag 0).
 *
 * Positions, normals and uv come per vertex with the corners' vertex indices, and each work-item
 * gathers its corners: the same floats as per-corner copies, without the host making them (three
 * arrays of F·3 rows) and sending them over.
 */

#include "common.h"

/* No fused multiply-adds: the original rounds every product (and a·b − b·a must be exactly 0). */
#pragma OPENCL FP_CONTRACT OFF

#define MIKK_FLT_MIN 1.17549435e-38f

static inline int not_zero3(float3 v)
{
    return fabs(v.x) > MIKK_FLT_MIN || fabs(v.y) > MIKK_FLT_MIN || fabs(v.z) > MIKK_FLT_MIN;
}

static inline float3 normalize_if_not_zero(float3 v)
{
    if (!not_zero3(v)) return v;
    return v * (1.0f / sqrt(v.x * v.x + v.y * v.y + v.z * v.z));
}

__kernel void triangle_terms(__global const float *positions, /* (V, 3) vertex positions */
                             __global const float *uv,        /* (V, 2) */
                             __global const int *corners,     /* (F·3,) vertex of each corner */
                             const uint triangle_count,
                             __global float *os_out,          /* (F, 3) */
                             __global uchar *flags)           /* (F,) */
{
    const uint f = get_global_id(0);
    if (f >= triangle_count) return;
    const int v0 = corners[3 * f + 0], v1 = corners[3 * f + 1], v2 = corners[3 * f + 2];
    const float3 p0 = vload3(v0, positions);
    const float3 p1 = vload3(v1, positions);
    const float3 p2 = vload3(v2, positions);
    const float2 u0 = vload2(v0, uv);
    const float2 u1 = vload2(v1, uv);
    const float2 u2 = vload2(v2, uv);
    const float2 e1 = u1 - u0;
    const float2 e2 = u2 - u0;
    const float3 d1 = p1 - p0;
    const float3 d2 = p2 - p0;
    const float area = e1.x * e2.y - e1.y * e2.x;
    const float3 os = e2.y * d1 - e1.y * d2;
    const float3 ot = -e2.x * d1 + e1.x * d2;
    const int preserving = area > 0.0f;
    float3 result = (float3)(0.0f);
    int contributes = 0;
    if (fabs(area) > MIKK_FLT_MIN) {
        const float length_s = sqrt(os.x * os.x + os.y * os.y + os.z * os.z);
        const float length_t = sqrt(ot.x * ot.x + ot.y * ot.y + ot.z * ot.z);
        const float sign = preserving ? 1.0f : -1.0f;
        if (length_s > MIKK_FLT_MIN) result = (sign / length_s) * os;
        const float magnitude_s = length_s / fabs(area);
        const float magnitude_t = length_t / fabs(area);
        contributes = magnitude_s > MIKK_FLT_MIN && magnitude_t > MIKK_FLT_MIN;
    }
    vstore3(result, f, os_out);
    flags[f] = (uchar)(preserving | (contributes << 1));
}

__kernel void corner_terms(__global const float *positions, /* (V, 3) */
                           __global const float *normals,   /* (V, 3) */
                           __global const int *corners,     /* (F·3,) vertex of each corner */
                           __global const float *os_in,     /* (F, 3) from triangle_terms */
                           __global const uchar *flags,     /* (F,) bit 1: contributes */
                           const uint corner_count,
                           __global float *weighted)        /* (F·3, 3): angle · unit projected Os */
{
    const uint c = get_global_id(0);
    if (c >= corner_count) return;
    const uint f = c / 3;
    const uint i = c - 3 * f;
    if ((flags[f] & 2) == 0) {
        vstore3((float3)(0.0f), c, weighted);
        return;
    }
    const float3 n = vload3(corners[c], normals);
    const float3 os = vload3(f, os_in);
    const float3 tangent = normalize_if_not_zero(os - dot(n, os) * n);
    const float3 here = vload3(corners[c], positions);
    const float3 previous = vload3(corners[3 * f + (i == 0 ? 2 : i - 1)], positions);
    const float3 following = vload3(corners[3 * f + (i == 2 ? 0 : i + 1)], positions);
    float3 v1 = previous - here;
    float3 v2 = following - here;
    v1 = normalize_if_not_zero(v1 - dot(n, v1) * n);
    v2 = normalize_if_not_zero(v2 - dot(n, v2) * n);
    const float cosine = clamp(dot(v1, v2), -1.0f, 1.0f);
    vstore3(acos(cosine) * tangent, c, weighted);
}

__kernel void finish_groups(__global const float *sums, /* (K, 3) */
                            const uint count,
                            __global float *unit,       /* (K, 3) */
                            __global uchar *nonzero)    /* (K,) */
{
    const uint k = get_global_id(0);
    if (k >= count) return;
    const float3 s = vload3(k, sums);
    vstore3(normalize_if_not_zero(s), k, unit);
    nonzero[k] = (uchar)not_zero3(s);
}
