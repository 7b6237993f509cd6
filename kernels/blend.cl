/* blend.cl — blend a detail normal map into a base normal map (docs/conventions.md, "Blending normal
 * maps"). Base n1 and detail n2 are tangent-space normals, float3 per texel, row-major.
 *
 *   METHOD_LINEAR              r = n1 + n2
 *   METHOD_PARTIAL_DERIVATIVE  r = (n1.xy·n2.z + n2.xy·n1.z, n1.z·n2.z)   (slopes add: n.xy/n.z)
 *   METHOD_WHITEOUT            r = (n1.xy + n2.xy, n1.z·n2.z)
 *   METHOD_UDN                 r = (n1.xy + n2.xy, n1.z)
 *   METHOD_RNM                 t = n1 + (0,0,1), u = (−n2.x, −n2.y, n2.z), r = t·dot(t,u)/t.z − u
 *   and the output is normalize(r), or (0, 0, 1) where r has no direction.
 *
 * Every input vector is first put in the upper hemisphere: z < 0 becomes 0, then it is
 * normalized (no direction left → (0, 0, 1)). That keeps RNM's t.z ≥ 1: the rotation is never
 * singular. Strength k (times the mask) scales the detail's slopes: n2' = normalize(k·n2.xy, n2.z).
 *
 * Sampling: output texel (col, row) reads the detail at ((col + ½)·scale_x − ½, (row + ½)·scale_y
 * − ½) in detail texels, bilinearly with wrapping (scale = tile·detail size / base size), and the
 * mask (HAS_MASK) the same way with its own scale and clamping at its edges. The four detail taps
 * are each made unit before they are averaged, and the average is normalized again.
 * DETAIL_ALIGNED (the host defines it when the detail repeats a whole number of times and exactly
 * covers the base, scale = 1): every sample falls on a texel centre, where the bilinear weights
 * are exactly 0, so the kernel reads that one texel (row % h, col % w) instead of four.
 */
/* unit_or_flat (no direction: |v| <= UNIT_OR_FLAT_MIN_LENGTH), wrap_index */
#include "common.h"

inline float3 upper_hemisphere(float3 v)
{
    v.z = fmax(v.z, 0.0f);
    return unit_or_flat(v);
}

__kernel void blend_normals(__global const float *base, const int width, const int height,
                            __global const float *detail, const int detail_width,
                            const int detail_height, const float detail_scale_x,
                            const float detail_scale_y, const float detail_y_sign,
                            __global const float *mask, const int mask_width, const int mask_height,
                            const float mask_scale_x, const float mask_scale_y,
                            const float strength, __global float *out)
{
    const int col = get_global_id(0), row = get_global_id(1);
    if (col >= width || row >= height)
        return;
    const int index = row * width + col;
    const float3 n1 = upper_hemisphere(vload3(index, base));

#ifdef DETAIL_ALIGNED
    float3 n2 = upper_hemisphere(vload3((row % detail_height) * detail_width + col % detail_width, detail));
#else
    /* detail: bilinear, wrapping */
    const float dx = ((float)col + 0.5f) * detail_scale_x - 0.5f;
    const float dy = ((float)row + 0.5f) * detail_scale_y - 0.5f;
    const float fx0 = floor(dx), fy0 = floor(dy);
    const float wx = dx - fx0, wy = dy - fy0;
    const int c0 = wrap_index((int)fx0, detail_width), c1 = wrap_index((int)fx0 + 1, detail_width);
    const int r0 = wrap_index((int)fy0, detail_height), r1 = wrap_index((int)fy0 + 1, detail_height);
    const float3 d00 = upper_hemisphere(vload3(r0 * detail_width + c0, detail));
    const float3 d01 = upper_hemisphere(vload3(r0 * detail_width + c1, detail));
    const float3 d10 = upper_hemisphere(vload3(r1 * detail_width + c0, detail));
    const float3 d11 = upper_hemisphere(vload3(r1 * detail_width + c1, detail));
    const float3 top = d00 * (1.0f - wx) + d01 * wx;
    const float3 bottom = d10 * (1.0f - wx) + d11 * wx;
    float3 n2 = unit_or_flat(top * (1.0f - wy) + bottom * wy);
#endif
    n2.y *= detail_y_sign;

    float k = strength;
#ifdef HAS_MASK
    {
        /* mask: bilinear, clamped at its edges */
        const float mx = ((float)col + 0.5f) * mask_scale_x - 0.5f;
        const float my = ((float)row + 0.5f) * mask_scale_y - 0.5f;
        const float gx0 = floor(mx), gy0 = floor(my);
        const float vx = mx - gx0, vy = my - gy0;
        const int a0 = clamp((int)gx0, 0, mask_width - 1), a1 = clamp((int)gx0 + 1, 0, mask_width - 1);
        const int b0 = clamp((int)gy0, 0, mask_height - 1), b1 = clamp((int)gy0 + 1, 0, mask_height - 1);
        const float m_top = mask[b0 * mask_width + a0] * (1.0f - vx) + mask[b0 * mask_width + a1] * vx;
        const float m_bottom = mask[b1 * mask_width + a0] * (1.0f - vx) + mask[b1 * mask_width + a1] * vx;
        k *= m_top * (1.0f - vy) + m_bottom * vy;
    }
#endif
    n2 = unit_or_flat((float3)(k * n2.x, k * n2.y, n2.z));

#if defined(METHOD_LINEAR)
    const float3 r = n1 + n2;
#elif defined(METHOD_PARTIAL_DERIVATIVE)
    const float3 r = (float3)(n1.x * n2.z + n2.x * n1.z, n1.y * n2.z + n2.y * n1.z, n1.z * n2.z);
#elif defined(METHOD_WHITEOUT)
    const float3 r = (float3)(n1.x + n2.x, n1.y + n2.y, n1.z * n2.z);
#elif defined(METHOD_UDN)
    const float3 r = (float3)(n1.x + n2.x, n1.y + n2.y, n1.z);
#elif defined(METHOD_RNM)
    const float3 t = (float3)(n1.x, n1.y, n1.z + 1.0f);
    const float3 u = (float3)(-n2.x, -n2.y, n2.z);
    const float3 r = t * (dot(t, u) / t.z) - u;
#else
#error "define one METHOD_*"
#endif
    vstore3(unit_or_flat(r), index, out);
}
