/* integrate.cl — the per-texel step of normal → height (DESIGN.md, "Normal → height"): slopes.
 *
 *   p = ∂h/∂col = −n.x / (s·n.z),   q = ∂h/∂row = +n.y / (s·n.z)   (OpenGL; Y_SIGN = −1: DirectX)
 *
 * with s the strength in texels. A texel with n.z ≤ MIN_Z·|n| (beyond 89.94°, or zero length)
 * has no finite slope: p = q = 0 there and its flag in `invalid` is set. The FFT and the
 * spectral division run on the host (scipy.fft); this kernel writes the float64 slope planes
 * they read when the device has doubles, float otherwise (REAL_IS_DOUBLE, common.h).
 */
#include "common.h"

#define MIN_Z 1e-3f

__kernel void slopes(__global const float *normals, const int count, const real inverse_strength,
                     const real y_sign, __global real *p, __global real *q, __global uchar *invalid)
{
    const int i = get_global_id(0);
    if (i >= count)
        return;
    const float3 n = vload3(i, normals);
    const float length = sqrt(dot(n, n));
    const int bad = !(n.z > MIN_Z * length);
    const real z = bad ? (real)1 : (real)n.z;
    const real scale = inverse_strength / z;
    p[i] = bad ? (real)0 : -(real)n.x * scale;
    q[i] = bad ? (real)0 : y_sign * (real)n.y * scale;
    invalid[i] = (uchar)bad;
}
