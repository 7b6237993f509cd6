/* occlusion.cl — ambient occlusion, bent normals and thickness of a surface, from rays generated
 * here and cast with the one ray caster's traversal (raycast.h). The NumPy reference is
 * normaltools/reference/occlusion.py; the math is derived in docs/bake.md ("Ambient occlusion").
 *
 * Directions (point index i, ray j of R, the 32-bit seed s; all integer arithmetic mod 2^32):
 *   key = pcg(pcg(s) + i), h1 = pcg(key), h2 = pcg(h1), with pcg the PCG hash of Jarzynski and
 *   Olano (JCGT 2020); the point's Cranley–Patterson rotation is r1 = (h1 >> 8)·2^-24,
 *   r2 = (h2 >> 8)·2^-24 (exact in float).
 *   The Hammersley point (j/R, φ2(j)), φ2 the base-2 radical inverse (bits of j reversed, read as
 *   a fraction: exact in float for j < 2^24), rotated: u1 = frac(j/R + r1), u2 = frac(φ2(j) + r2).
 *   Cosine-weighted (Malley): ρ = √u1, φ = 2π·u2, local d = (ρ cos φ, ρ sin φ, √(1 − u1)), so
 *   cos²θ = 1 − u1 is uniform: pdf cos θ / π. In object space d = x·b1 + y·b2 + z·m with (b1, b2, m)
 *   Duff et al.'s right-handed basis (frames.h; finite for every unit m, m = (0, 0, −1) included),
 *   m = n for AO, m = −n for thickness. z ≥ 2^-12 > 0: no ray lies in the tangent plane.
 *
 * ambient_occlusion: origin p + offset·n; a ray is occluded when any triangle lies at
 *   tmin < t < distance (any hit). ao = unoccluded rays / R (the cosine weighting is in the
 *   pdf); bent = normalize(Σ unoccluded d), n where every ray is occluded (each d has d·n > 0, so
 *   a non-empty sum is never zero).
 * thickness: origin p − offset·n, rays about −n, nearest hit at tmin < t < distance; a miss counts
 *   as distance; the result is the mean of those distances over the R rays.
 *
 * One work-item per point, its R rays in a loop (one origin: the rays share the top of the tree),
 * scalar code per work-item as raycast.cl's casts (SCALAR_WORK_ITEMS). `first` is the index of
 * the batch's first point in the whole set, so a batch draws the directions the whole set would.
 * Arrays of 3-vectors are packed (vload3).
 *
 * Options: STACK_SIZE (raycast.h).
 */
#pragma OPENCL FP_CONTRACT OFF

/* ray_t, make_ray, traverse, SCALAR_WORK_ITEMS */
#include "raycast.h"
/* duff_first_vector */
#include "frames.h"

/* The PCG hash (Jarzynski and Olano 2020, "Hash Functions for GPU Rendering"): one LCG step and
 * PCG's RXS-M-XS output permutation; a bijection of 32-bit words. */
static uint pcg_hash(uint v)
{
    const uint state = v * 747796405u + 2891336453u;
    const uint word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

/* The base-2 radical inverse of j < 2^24 as a float in [0, 1): its 24 low bits reversed, · 2^-24. */
static float radical_inverse_2(uint j)
{
    uint r = j;
    r = ((r >> 1) & 0x55555555u) | ((r & 0x55555555u) << 1);
    r = ((r >> 2) & 0x33333333u) | ((r & 0x33333333u) << 2);
    r = ((r >> 4) & 0x0F0F0F0Fu) | ((r & 0x0F0F0F0Fu) << 4);
    r = ((r >> 8) & 0x00FF00FFu) | ((r & 0x00FF00FFu) << 8);
    r = (r >> 16) | (r << 16);
    return (float)(r >> 8) * 0x1p-24f;
}

/* Ray j of rays about the unit m, in the basis (b1, b2, m), for the rotation (r1, r2). */
static float3 cosine_direction(uint j, int rays, float r1, float r2, float3 b1, float3 b2, float3 m)
{
    float u1 = (float)j / (float)rays + r1;
    u1 = u1 >= 1.0f ? u1 - 1.0f : u1;
    float u2 = radical_inverse_2(j) + r2; /* both multiples of 2^-24 below 1: exact */
    u2 = u2 >= 1.0f ? u2 - 1.0f : u2;
    const float rho = sqrt(u1);
    const float z = sqrt(1.0f - u1);
    return (rho * cospi(2.0f * u2)) * b1 + (rho * sinpi(2.0f * u2)) * b2 + z * m;
}

/* The rotation (r1, r2) of point `index` for `seed`. */
static float2 point_rotation(uint index, uint seed)
{
    const uint h1 = pcg_hash(pcg_hash(pcg_hash(seed) + index));
    const uint h2 = pcg_hash(h1);
    return (float2)((float)(h1 >> 8) * 0x1p-24f, (float)(h2 >> 8) * 0x1p-24f);
}

__kernel SCALAR_WORK_ITEMS void ambient_occlusion(__global const float *nodes, __global const float *blocks,
                                                  __global const float *points, __global const float *normals,
                                                  const int count, const uint first, const int rays,
                                                  const uint seed, const float distance, const float offset,
                                                  const float tmin, __global float *out_ao,
                                                  __global float *out_bent)
{
    const int i = get_global_id(0);
    if (i >= count)
        return;
    const float3 n = vload3(i, normals);
    const float3 origin = vload3(i, points) + offset * n;
    const float3 b1 = duff_first_vector(n);
    const float3 b2 = cross(n, b1);
    const float2 r = point_rotation(first + (uint)i, seed);
    float3 bent = (float3)(0.0f);
    int unoccluded = 0;
    for (int j = 0; j < rays; ++j) {
        const float3 d = cosine_direction((uint)j, rays, r.x, r.y, b1, b2, n);
        ray_t ray = make_ray(origin, d);
        float t, u, v;
        if (traverse(&ray, nodes, blocks, tmin, distance, 1, &t, &u, &v) < 0) {
            bent += d;
            ++unoccluded;
        }
    }
    out_ao[i] = (float)unoccluded / (float)rays;
    vstore3(unoccluded > 0 ? normalize(bent) : n, i, out_bent);
}

__kernel SCALAR_WORK_ITEMS void thickness(__global const float *nodes, __global const float *blocks,
                                          __global const float *points, __global const float *normals,
                                          const int count, const uint first, const int rays,
                                          const uint seed, const float distance, const float offset,
                                          const float tmin, __global float *out_thickness)
{
    const int i = get_global_id(0);
    if (i >= count)
        return;
    const float3 m = -vload3(i, normals);
    const float3 origin = vload3(i, points) + offset * m;
    const float3 b1 = duff_first_vector(m);
    const float3 b2 = cross(m, b1);
    const float2 r = point_rotation(first + (uint)i, seed);
    float sum = 0.0f;
    for (int j = 0; j < rays; ++j) {
        ray_t ray = make_ray(origin, cosine_direction((uint)j, rays, r.x, r.y, b1, b2, m));
        float t = distance, u, v;
        sum += traverse(&ray, nodes, blocks, tmin, distance, 0, &t, &u, &v) >= 0 ? t : distance;
    }
    out_thickness[i] = sum / (float)rays;
}
