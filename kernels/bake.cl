/* bake.cl — the per-texel work of baking (docs/conventions.md, "Shading (tangent space)": baking and
 * shading are exact inverses; the NumPy reference is normaltools/reference/bake.py).
 *
 * The per-pixel frame of the low mesh, with vN and vT interpolated and not renormalized and w
 * the vertex sign: columns vT, B = w·cross(vN, vT), vN (the shading rule).
 *   object → tangent: n_t ∝ [vT B vN]⁻¹ · n, by Cramer's rule: the rows of the inverse are
 *     (B × vN, vN × vT, vT × B)/det, det = vT · (B × vN); only det's sign matters before the
 *     normalization; components below FLAT_SNAP times the largest (float noise) become 0, so
 *     that a flat result encodes as (128, 128, 255). |det| <= SINGULAR_FRAME or a zero result: the flat normal (0, 0, 1), flag 2.
 *   tangent → object: normalize(x·vT + y·B + z·vN); a zero result gives normalize(vN), flag 2.
 *
 * bake_texels, one work-item per sample: the high mesh's vertex normals interpolated at the ray's
 * hit (weights 1 − b1 − b2, b1, b2) and normalized, then left in object space or expressed in the
 * frame. A miss (triangle < 0): flag 1, the flat normal in tangent space, normalize(vN) in object
 * space. change_frame, one work-item per texel: the conversion alone, for existing maps
 * (-DTO_OBJECT for tangent → object). Arrays of 3-vectors are packed (vload3).
 */

#pragma OPENCL FP_CONTRACT OFF

/* unit_or, FLAT_NORMAL */
#include "common.h"

#define SINGULAR_FRAME 1e-12f
#define FLAT_SNAP 1.9073486328125e-06f /* 2^-19 relative to the largest component: float noise -> 0 */
/* The bake's threshold: only a zero (or NaN) length has no direction, the rule of the reference
 * (normaltools/reference/bake.py tests length > 0). Kept apart from common.h's
 * UNIT_OR_FLAT_MIN_LENGTH (1e-6), which would flag and flatten the shortest results instead. */
#define BAKE_MIN_LENGTH 0.0f
#define MISSED 1
#define SINGULAR 2

/* unit_or with BAKE_MIN_LENGTH, raising SINGULAR in *flag where v has no direction. */
static inline float3 unit_or_singular(float3 v, float3 fallback, uchar *flag)
{
    int had_direction;
    const float3 unit = unit_or(v, BAKE_MIN_LENGTH, fallback, &had_direction);
    if (!had_direction)
        *flag |= SINGULAR;
    return unit;
}

static inline float3 to_tangent(float3 n, float3 vn, float3 vt, float w, uchar *flag)
{
    const float3 b = w * cross(vn, vt);
    const float3 r0 = cross(b, vn);
    const float3 r1 = cross(vn, vt);
    const float3 r2 = cross(vt, b);
    const float det = dot(vt, r0);
    if (!(fabs(det) > SINGULAR_FRAME)) {
        *flag |= SINGULAR;
        return FLAT_NORMAL;
    }
    float3 solved = (det > 0.0f ? 1.0f : -1.0f) * (float3)(dot(r0, n), dot(r1, n), dot(r2, n));
    const float scale = fmax(fabs(solved.x), fmax(fabs(solved.y), fabs(solved.z)));
    solved = select(solved, (float3)(0.0f), isless(fabs(solved), FLAT_SNAP * scale));
    return unit_or_singular(solved, FLAT_NORMAL, flag);
}

static inline float3 to_object(float3 nt, float3 vn, float3 vt, float w, uchar *flag)
{
    const float3 b = w * cross(vn, vt);
    const float3 world = nt.x * vt + nt.y * b + nt.z * vn;
    uchar ignored = 0;
    return unit_or_singular(world, unit_or_singular(vn, FLAT_NORMAL, &ignored), flag);
}

__kernel void bake_texels(__global const float *low_normal,   /* (R, 3) interpolated vN */
                          __global const float *low_tangent,  /* (R, 4) interpolated vT, w */
                          __global const int *triangle,       /* (R,) hit on the high mesh, −1 */
                          __global const float *barycentric,  /* (R, 2) */
                          __global const float *high_normals, /* (V, 3) */
                          __global const int *high_indices,   /* (F, 3) */
                          const uint count,
                          const int object_space,
                          __global float *out,                /* (R, 3) */
                          __global uchar *flags)              /* (R,) */
{
    const uint r = get_global_id(0);
    if (r >= count) return;
    const float3 vn = vload3(r, low_normal);
    const float4 tangent = vload4(r, low_tangent);
    const float3 vt = tangent.xyz;
    uchar flag = 0;
    float3 result;
    const int f = triangle[r];
    if (f < 0) {
        flag = MISSED;
        uchar ignored = 0;
        result = object_space ? unit_or_singular(vn, FLAT_NORMAL, &ignored) : FLAT_NORMAL;
    } else {
        const float b1 = barycentric[2 * r], b2 = barycentric[2 * r + 1];
        const float3 n0 = vload3(high_indices[3 * f], high_normals);
        const float3 n1 = vload3(high_indices[3 * f + 1], high_normals);
        const float3 n2 = vload3(high_indices[3 * f + 2], high_normals);
        const float3 nh = unit_or_singular((1.0f - b1 - b2) * n0 + b1 * n1 + b2 * n2, vn, &flag);
        result = object_space ? nh : to_tangent(nh, vn, vt, tangent.w, &flag);
    }
    vstore3(result, r, out);
    flags[r] = flag;
}

__kernel void change_frame(__global const float *normals,     /* (R, 3) map values */
                           __global const float *low_normal,  /* (R, 3) */
                           __global const float *low_tangent, /* (R, 4) */
                           const uint count,
                           __global float *out,
                           __global uchar *flags)
{
    const uint r = get_global_id(0);
    if (r >= count) return;
    const float3 n = vload3(r, normals);
    const float3 vn = vload3(r, low_normal);
    const float4 tangent = vload4(r, low_tangent);
    uchar flag = 0;
#ifdef TO_OBJECT
    const float3 result = to_object(n, vn, tangent.xyz, tangent.w, &flag);
#else
    const float3 result = to_tangent(n, vn, tangent.xyz, tangent.w, &flag);
#endif
    vstore3(result, r, out);
    flags[r] = flag;
}
