/* codec.cl — normals to and from their stored forms (docs/conventions.md, "Encoding normals").
 *
 *   rgb   c = n·0.5 + 0.5, three channels (the lecture notes' encoding)
 *   xy    c = (n.x, n.y)·0.5 + 0.5, two channels; decode z = sqrt(max(0, 1 − x² − y²))
 *   oct   octahedral (Cigolle et al., JCGT 2014): p = n.xy / (|x| + |y| + |z|), and for z < 0
 *         p = (1 − |p.yx|)·signNotZero(p), folding the lower hemisphere over the diagonals;
 *         c = p·0.5 + 0.5. signNotZero(0) = +1, so the folds of the axes are defined.
 *         Integer storage uses their "precise" code: of the four codes around c (floor or
 *         ceiling per coordinate) the one whose decoded direction is closest to n; on ties the
 *         rounded code wins.
 *
 * Storage: STORAGE_UNORM8 / STORAGE_UNORM16 (round to nearest even after clamping, common.h),
 * STORAGE_HALF (vstore_half: round to nearest even) or STORAGE_FLOAT. One work item per vector.
 *
 * Decoding: a vector shorter than MIN_LENGTH (0.01) has no direction; it becomes the flat normal
 * (0, 0, 1) and its flag in `invalid` is set — never a NaN. Octahedral and xy decodes cannot be
 * that short (their L1 length is 1, their z fills the unit circle).
 */
#include "common.h"

/* No fused multiply-adds: xy's z = sqrt(1 − x² − y²) cancels near the rim, where fusing would
 * move z by more than the reference's float32 rounding does (1e-5 at 16 bits). */
#pragma OPENCL FP_CONTRACT OFF

#define MIN_LENGTH 0.01f
#define TIE_MARGIN 0.9999f

#if defined(ENCODING_RGB)
#define STORED_CHANNELS 3
#else
#define STORED_CHANNELS 2
#endif

#if defined(STORAGE_UNORM8)
typedef uchar stored_t;
#define STORE(c) UNORM8_FROM_UNIT(c)
#define LOAD(q) UNIT_FROM_UNORM8(q)
#elif defined(STORAGE_UNORM16)
typedef ushort stored_t;
#define STORE(c) UNORM16_FROM_UNIT(c)
#define LOAD(q) UNIT_FROM_UNORM16(q)
#elif defined(STORAGE_FLOAT)
typedef float stored_t;
#define STORE(c) (c)
#define LOAD(q) (q)
#elif !defined(STORAGE_HALF)
#error "define one STORAGE_*"
#endif

inline float sign_not_zero(float v) { return v >= 0.0f ? 1.0f : -1.0f; }

/* Octahedral coordinates in [−1, 1]² → the (unnormalized) direction they stand for. */
inline float3 octahedral_direction(float x, float y)
{
    const float z = 1.0f - fabs(x) - fabs(y);
    return z < 0.0f ? (float3)((1.0f - fabs(y)) * sign_not_zero(x), (1.0f - fabs(x)) * sign_not_zero(y), z)
                    : (float3)(x, y, z);
}

/* How far the code (cx, cy) of `largest` decodes from n: the squared sine of the angle.
 * Written out rather than with cross() and dot(): the cross product cancels (the sines are
 * 1e-5 at 16 bits), and built-ins may fuse or reorder inside, as Intel's CPU runtime does, which
 * moved a code's choice by one against the reference's separately rounded products and sums. */
inline float closeness(float cx, float cy, float largest, float3 n)
{
    const float3 d = octahedral_direction(RANGE_EXPAND(cx / largest), RANGE_EXPAND(cy / largest));
    const float3 c = (float3)(d.y * n.z - d.z * n.y, d.z * n.x - d.x * n.z, d.x * n.y - d.y * n.x);
    return (c.x * c.x + c.y * c.y + c.z * c.z) / (d.x * d.x + d.y * d.y + d.z * d.z);
}

inline void put(__global void *out, size_t index, float value)
{
#if defined(STORAGE_HALF)
    vstore_half(value, index, (__global half *)out);
#else
    ((__global stored_t *)out)[index] = STORE(value);
#endif
}

inline float get(__global const void *in, size_t index)
{
#if defined(STORAGE_HALF)
    return vload_half(index, (__global const half *)in);
#else
    return LOAD(((__global const stored_t *)in)[index]);
#endif
}

__kernel void encode_normals(__global const float *normals, const int count, __global void *out)
{
    const int i = get_global_id(0);
    if (i >= count)
        return;
#if defined(ENCODING_OCT)
    /* Scale by a power of two (exact) so the largest |component| lies in [1, 2): the L1 norm
     * of [3e38, −3e38, 0] would overflow, and unit vectors keep every bit. */
    const float3 raw = vload3(i, normals);
    int exponent;
    frexp(fmax(fmax(fabs(raw.x), fabs(raw.y)), fabs(raw.z)), &exponent);
    const float3 n = ldexp(raw, (int3)(1 - exponent));
#else
    const float3 n = vload3(i, normals);
#endif
    const size_t o = (size_t)i * STORED_CHANNELS;
#if defined(ENCODING_RGB)
    put(out, o + 0, RANGE_COMPRESS(n.x));
    put(out, o + 1, RANGE_COMPRESS(n.y));
    put(out, o + 2, RANGE_COMPRESS(n.z));
#elif defined(ENCODING_XY)
    put(out, o + 0, RANGE_COMPRESS(n.x));
    put(out, o + 1, RANGE_COMPRESS(n.y));
#else
    const float l1 = fabs(n.x) + fabs(n.y) + fabs(n.z);
    float px = n.x / l1, py = n.y / l1;
    if (n.z < 0.0f) {
        const float fx = (1.0f - fabs(py)) * sign_not_zero(px);
        const float fy = (1.0f - fabs(px)) * sign_not_zero(py);
        px = fx;
        py = fy;
    }
#if defined(STORAGE_UNORM8) || defined(STORAGE_UNORM16)
#if defined(STORAGE_UNORM8)
    const float largest = 255.0f;
#else
    const float largest = 65535.0f;
#endif
    const float sx = clamp(RANGE_COMPRESS(px) * largest, 0.0f, largest);
    const float sy = clamp(RANGE_COMPRESS(py) * largest, 0.0f, largest);
    const float lx = floor(sx), ly = floor(sy);
    const float hx = fmin(lx + 1.0f, largest), hy = fmin(ly + 1.0f, largest);
    /* Closeness is the squared sine |d × n|² / |d|²: at 16 bits the candidates' cosines differ
     * by less than float32 resolves near 1, their sines do not. The rounded code is the first
     * candidate and is only replaced by one closer by more than rounding (a relative 1e-4), so
     * ties keep round-to-nearest: the flat normal, equally far from its four neighbours up to
     * the rounding of 127/255 against 128/255, stays (128, 128). */
    float best_x = rint(sx), best_y = rint(sy);
    float best_sine = closeness(best_x, best_y, largest, n);
    for (int candidate = 0; candidate < 4; ++candidate) {
        const float cx = (candidate & 1) ? hx : lx;
        const float cy = (candidate & 2) ? hy : ly;
        const float sine = closeness(cx, cy, largest, n);
        if (sine < best_sine * TIE_MARGIN) {
            best_sine = sine;
            best_x = cx;
            best_y = cy;
        }
    }
    ((__global stored_t *)out)[o + 0] = (stored_t)best_x;
    ((__global stored_t *)out)[o + 1] = (stored_t)best_y;
#else
    put(out, o + 0, RANGE_COMPRESS(px));
    put(out, o + 1, RANGE_COMPRESS(py));
#endif
#endif
}

__kernel void decode_normals(__global const void *in, const int count, const int renormalize,
                             __global float *normals, __global uchar *invalid)
{
    const int i = get_global_id(0);
    if (i >= count)
        return;
    const size_t o = (size_t)i * STORED_CHANNELS;
    const float x = RANGE_EXPAND(get(in, o + 0));
    const float y = RANGE_EXPAND(get(in, o + 1));
    float3 v;
    uchar bad = 0;
#if defined(ENCODING_OCT)
    v = normalize(octahedral_direction(x, y));
#else
#if defined(ENCODING_XY)
    v = (float3)(x, y, sqrt(fmax(0.0f, 1.0f - x * x - y * y)));
#else
    v = (float3)(x, y, RANGE_EXPAND(get(in, o + 2)));
#endif
    const float length_ = length(v);
    if (length_ < MIN_LENGTH) {
        v = FLAT_NORMAL;
        bad = 1;
    } else if (renormalize) {
        v = v / length_;
    }
#endif
    vstore3(v, i, normals);
    invalid[i] = bad;
}
