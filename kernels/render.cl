/* render.cl — the device-resident frame's glue between the camera cast, interpolate and shade
 * (normaltools/render/frame.py; docs/render.md "Shading" step 2 and "Camera").
 *
 * Samples are stored in Camera.rays order: sample (i, j) of pixel (col, row) at
 * ((row·W + col)·n + j)·n + i, n×n per pixel; the fine grid of samples is (W·n) × (H·n).
 * n is the build option SUPERSAMPLE (samples.h, which raycast.cl's cast_camera shares).
 *
 * sample_lod: per sample, hit = triangle >= 0 (as uchar) and, with a mip chain, the mip level
 *   λ = ½·log₂(footprint²) clamped to [-64, 64], footprint² = max over the two grid axes of the
 *   smaller of the forward and backward squared uv steps (in level-0 texels) to a neighbouring
 *   sample, a step counting only where both samples hit (0 where neither neighbour does), the
 *   rule of renderer.mip_lod.
 * resolve: per pixel, the mean of its n² colours and the fraction of its samples that hit, as
 *   one float4 (r, g, b, coverage).
 */
#pragma OPENCL FP_CONTRACT OFF

/* SUPERSAMPLE, sample_index */
#include "samples.h"

/* Squared texel step from sample a to sample b, +inf unless both hit. */
static float step2(__global const float *uvs, __global const int *triangle, int a, int b, float2 scale)
{
    if (triangle[a] < 0 || triangle[b] < 0)
        return INFINITY;
    float2 d = vload2(b, uvs) * scale - vload2(a, uvs) * scale;
    return d.x * d.x + d.y * d.y;
}

__kernel void sample_lod(__global const int *triangle, __global const float *uvs, const int width,
                         const int height, const float texture_width,
                         const float texture_height, const int with_lod, __global uchar *out_hit,
                         __global float *out_lod)
{
    int gx = get_global_id(0), gy = get_global_id(1);
    int columns = width * SUPERSAMPLE, rows = height * SUPERSAMPLE;
    if (gx >= columns || gy >= rows)
        return;
    int i = sample_index(gx, gy, width);
    out_hit[i] = triangle[i] >= 0;
    if (!with_lod)
        return;
    float2 scale = (float2)(texture_width, texture_height);
    float across = fmin(gx + 1 < columns ? step2(uvs, triangle, i, sample_index(gx + 1, gy, width), scale) : INFINITY,
                        gx > 0 ? step2(uvs, triangle, sample_index(gx - 1, gy, width), i, scale) : INFINITY);
    float down = fmin(gy + 1 < rows ? step2(uvs, triangle, i, sample_index(gx, gy + 1, width), scale) : INFINITY,
                      gy > 0 ? step2(uvs, triangle, sample_index(gx, gy - 1, width), i, scale) : INFINITY);
    across = isfinite(across) ? across : 0.0f;
    down = isfinite(down) ? down : 0.0f;
    float footprint2 = fmax(across, down);
    out_lod[i] = clamp(0.5f * log2(fmax(footprint2, 1e-30f)), -64.0f, 64.0f);
}

__kernel void resolve(__global const float *colors, __global const uchar *hit, const int pixels,
                      const int samples, __global float *out_pixels)
{
    int p = get_global_id(0);
    if (p >= pixels)
        return;
    float3 sum = (float3)(0.0f);
    int hits = 0;
    for (int s = 0; s < samples; ++s) {
        sum += vload3(p * samples + s, colors);
        hits += hit[p * samples + s];
    }
    vstore4((float4)(sum / (float)samples, (float)hits / (float)samples), p, out_pixels);
}
