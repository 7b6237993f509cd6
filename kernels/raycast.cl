/* raycast.cl — rays against a triangle BVH: nearest hit, any hit (shadow rays), the camera's
 * primary rays, and the LBVH hierarchy build. The traversal and the triangle test (the math, the
 * layout of the nodes, the watertight test and why contraction is off) are in raycast.h, which
 * occlusion.cl includes too.
 *
 * One ray per work-item, run as scalar code: the casts carry vec_type_hint(float8) (the node test's
 * width), which tells Intel's CPU compiler not to pack work-items into SIMD lanes. Packed 16 wide
 * (its choice for a local size that is a multiple of 16), the lanes walk divergent paths in
 * lockstep and the private stacks become gathers and scatters: 1024² primary rays on the 50k torus
 * took 335-350 ms of CPU time packed and 180-185 ms scalar, shadow rays 210-225 against 125, bake
 * rays 165-170 against 100-105 (CPU time of the runtime's threads, load 5.7 on 2 cores; sub-groups
 * of 4 or 8 lanes: 320-350 ms; cast_camera's 8×8 tiles already ran scalar, 8 being no multiple of
 * 16, and 16×16 tiles took 325 ms packed). PoCL ignores the hint. occlusion.cl's kernels follow
 * the same rule.
 */
#pragma OPENCL FP_CONTRACT OFF

/* ray_t, make_ray, traverse, SCALAR_WORK_ITEMS */
#include "raycast.h"

/* Nearest hit per ray: t (-1 on a miss), caller's triangle index (-1), barycentrics (b1, b2). */
__kernel SCALAR_WORK_ITEMS void cast_nearest(__global const float *nodes, __global const float *blocks,
                           __global const int *triangle_ids, __global const float *origins,
                           __global const float *directions, __global const float *tmax_per_ray,
                           const float tmin, const int count,
                           __global float *out_t, __global int *out_triangle,
                           __global float *out_barycentric)
{
    int i = get_global_id(0);
    if (i >= count)
        return;
    ray_t ray = make_ray(vload3(i, origins), vload3(i, directions));
    float t = -1.0f, b1 = 0.0f, b2 = 0.0f;
    int k = traverse(&ray, nodes, blocks, tmin, tmax_per_ray[i], 0, &t, &b1, &b2);
    out_t[i] = k >= 0 ? t : -1.0f;
    out_triangle[i] = k >= 0 ? triangle_ids[k] : -1;
    vstore2(k >= 0 ? (float2)(b1, b2) : (float2)(0.0f, 0.0f), i, out_barycentric);
}

/* Primary rays generated on the device (docs/render.md "Camera"), bit for bit those of
 * Camera.rays: with k = tan(fov/2) and the basis in double, the sample at image point (x, y)
 * (x = col + (i + 1/2)/n, y = row + (j + 1/2)/n) has
 *   column part float(forward + k(2x/W - 1)(W/H) right), row part float(k(1 - 2y/H) true_up),
 * summed in float and divided by its float length sqrt((dx·dx + dy·dy) + dz·dz).
 * camera (doubles): eye xyz, forward xyz, right xyz, true_up xyz, k; n is the build option
 * SUPERSAMPLE (a constant: the index arithmetic divides by a constant). The work-items form the
 * (W·n) × (H·n) grid of samples; sample (i, j) of pixel (col, row) is written at
 * ((row·W + col)·n + j)·n + i, the order of Camera.rays (samples.h, which render.cl shares). */
#ifdef HAVE_DOUBLE
typedef double camera_real;
#define CAMERA_REAL3 double3
#else
typedef float camera_real;
#define CAMERA_REAL3 float3
#endif

/* SUPERSAMPLE, sample_index */
#include "samples.h"

static float3 camera_direction(__constant camera_real *camera, int width, int height, int gx, int gy)
{
    const int n = SUPERSAMPLE;
    CAMERA_REAL3 forward = (CAMERA_REAL3)(camera[3], camera[4], camera[5]);
    CAMERA_REAL3 right = (CAMERA_REAL3)(camera[6], camera[7], camera[8]);
    CAMERA_REAL3 true_up = (CAMERA_REAL3)(camera[9], camera[10], camera[11]);
    camera_real k = camera[12];
    camera_real x = (camera_real)(gx / n) + ((camera_real)(gx % n) + (camera_real)0.5) / (camera_real)n;
    camera_real y = (camera_real)(gy / n) + ((camera_real)(gy % n) + (camera_real)0.5) / (camera_real)n;
    camera_real aspect = (camera_real)width / (camera_real)height;
    camera_real sx = k * ((camera_real)2 * x / (camera_real)width - (camera_real)1) * aspect;
    camera_real sy = k * ((camera_real)1 - (camera_real)2 * y / (camera_real)height);
    CAMERA_REAL3 column = forward + sx * right;
    CAMERA_REAL3 row = sy * true_up;
    float3 d = (float3)((float)row.x, (float)row.y, (float)row.z)
             + (float3)((float)column.x, (float)column.y, (float)column.z);
    float length = sqrt((d.x * d.x + d.y * d.y) + d.z * d.z);
    return d / length;
}

__kernel SCALAR_WORK_ITEMS void cast_camera(__global const float *nodes, __global const float *blocks,
                          __global const int *triangle_ids, __constant camera_real *camera,
                          const int width, const int height,
                          __global float *out_t, __global int *out_triangle,
                          __global float *out_barycentric)
{
    const int n = SUPERSAMPLE;
    int gx = get_global_id(0), gy = get_global_id(1);
    if (gx >= width * n || gy >= height * n)
        return;
    int i = sample_index(gx, gy, width);
    float3 origin = (float3)((float)camera[0], (float)camera[1], (float)camera[2]);
    ray_t ray = make_ray(origin, camera_direction(camera, width, height, gx, gy));
    float t = -1.0f, b1 = 0.0f, b2 = 0.0f;
    int k = traverse(&ray, nodes, blocks, 0.0f, INFINITY, 0, &t, &b1, &b2);
    out_t[i] = k >= 0 ? t : -1.0f;
    out_triangle[i] = k >= 0 ? triangle_ids[k] : -1;
    vstore2(k >= 0 ? (float2)(b1, b2) : (float2)(0.0f, 0.0f), i, out_barycentric);
}

/* Whether anything lies on each ray within (tmin, tmax): 1 occluded, 0 free. */
__kernel SCALAR_WORK_ITEMS void cast_any(__global const float *nodes, __global const float *blocks,
                       __global const float *origins, __global const float *directions,
                       __global const float *tmax_per_ray, const float tmin, const int count,
                       __global uchar *out_occluded)
{
    int i = get_global_id(0);
    if (i >= count)
        return;
    ray_t ray = make_ray(vload3(i, origins), vload3(i, directions));
    float t, b1, b2;
    out_occluded[i] = traverse(&ray, nodes, blocks, tmin, tmax_per_ray[i], 1, &t, &b1, &b2) >= 0;
}

/* lbvh_hierarchy — Karras (HPG 2012, section 4): the binary radix tree over n sorted distinct
 * 64-bit keys (Morton code << 32 | triangle index), one work-item per internal node i = 0..n-2
 * (node 0 is the root). delta(i, j) = clz(key_i ^ key_j), -1 outside 0..n-1. The direction d of
 * node i's range is towards the neighbour sharing the longer prefix; its other end j is found by
 * an exponential then a binary search for the farthest key sharing more than delta(i, i - d)
 * bits; the split gamma by a binary search for the last key sharing more than delta(i, j) bits.
 * Children: internal nodes (>= 0) or leaves (-1 - leaf index). Mirrors
 * normaltools/reference/raycast.py karras_hierarchy. */
static int prefix_delta(__global const ulong *keys, int n, int i, long j)
{
    if (j < 0 || j >= n)
        return -1;
    return (int)clz(keys[i] ^ keys[j]);
}

__kernel void lbvh_hierarchy(__global const ulong *keys, const int n, __global int *out_left,
                             __global int *out_right, __global int *out_first, __global int *out_last)
{
    int i = get_global_id(0);
    if (i >= n - 1)
        return;
    int d = prefix_delta(keys, n, i, i + 1) - prefix_delta(keys, n, i, i - 1) > 0 ? 1 : -1;
    int delta_min = prefix_delta(keys, n, i, i - d);
    long lmax = 2;
    while (prefix_delta(keys, n, i, i + lmax * d) > delta_min)
        lmax *= 2;
    long length = 0;
    for (long t = lmax / 2; t >= 1; t /= 2)
        if (prefix_delta(keys, n, i, i + (length + t) * d) > delta_min)
            length += t;
    long j = i + length * d;
    int delta_node = prefix_delta(keys, n, i, j);
    long split = 0, t;
    long divisor = 2;
    do {
        t = (length + divisor - 1) / divisor;
        if (prefix_delta(keys, n, i, i + (split + t) * d) > delta_node)
            split += t;
        divisor *= 2;
    } while (t > 1);
    long gamma = i + split * d + min(d, 0);
    long first = min((long)i, j), last = max((long)i, j);
    out_left[i] = first == gamma ? (int)(-1 - gamma) : (int)gamma;
    out_right[i] = last == gamma + 1 ? (int)(-1 - (gamma + 1)) : (int)(gamma + 1);
    out_first[i] = (int)first;
    out_last[i] = (int)last;
}
