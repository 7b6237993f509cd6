/* curvature.cl — mean curvature from a normal map (docs/conventions.md, "Reading a normal map").
 *
 *   κ = ½·div(n.x, n.y) = ½·(∂n.x/∂col − Y_SIGN·∂n.y/∂row)   (v = −row; Y_SIGN = +1 OpenGL, −1 DirectX)
 *
 * positive where convex. Three passes over float2 planes (n.x, n.y):
 *   unit_xy        normalize each normal (zero length → flat, xy = 0) and keep its xy;
 *   gaussian_rows / gaussian_columns
 *                  a separable Gaussian of σ texels, taps exp(−t²/2σ²) for |t| ≤ radius,
 *                  normalized on the host; border addressing through index tables built with
 *                  borders.border_index (wrap or reflect), so the kernel never branches on edges;
 *   divergence     central differences through the same tables, accumulated into `total` with
 *                  weight `scale_weight` (1 / number of scales): κ for several σ averaged.
 */
/* unit_or_flat: no direction where |n| <= UNIT_OR_FLAT_MIN_LENGTH */
#include "common.h"

__kernel void unit_xy(__global const float *normals, const int count, __global float2 *xy)
{
    const int i = get_global_id(0);
    if (i >= count)
        return;
    xy[i] = unit_or_flat(vload3(i, normals)).xy; /* flat: xy = 0 */
}

/* along a row: out(r, c) = Σ_t w[t]·in(r, col_table[c + t]); col_table has width + 2·radius entries */
__kernel void gaussian_rows(__global const float2 *in, const int width, const int height,
                            __global const float *weights, const int radius,
                            __global const int *col_table, __global float2 *out)
{
    const int col = get_global_id(0), row = get_global_id(1);
    if (col >= width || row >= height)
        return;
    __global const float2 *line = in + (size_t)row * width;
    float2 sum = (float2)(0.0f, 0.0f);
    for (int t = 0; t <= 2 * radius; ++t)
        sum += weights[t] * line[col_table[col + t]];
    out[(size_t)row * width + col] = sum;
}

__kernel void gaussian_columns(__global const float2 *in, const int width, const int height,
                               __global const float *weights, const int radius,
                               __global const int *row_table, __global float2 *out)
{
    const int col = get_global_id(0), row = get_global_id(1);
    if (col >= width || row >= height)
        return;
    float2 sum = (float2)(0.0f, 0.0f);
    for (int t = 0; t <= 2 * radius; ++t)
        sum += weights[t] * in[(size_t)row_table[row + t] * width + col];
    out[(size_t)row * width + col] = sum;
}

/* tables of width + 2 and height + 2 entries: index 0 is position −1 */
__kernel void divergence(__global const float2 *xy, const int width, const int height,
                         __global const int *col_table, __global const int *row_table,
                         const float y_sign, const float scale_weight, __global float *total)
{
    const int col = get_global_id(0), row = get_global_id(1);
    if (col >= width || row >= height)
        return;
    const float right = xy[(size_t)row * width + col_table[col + 2]].x;
    const float left = xy[(size_t)row * width + col_table[col]].x;
    const float below = xy[(size_t)row_table[row + 2] * width + col].y;
    const float above = xy[(size_t)row_table[row] * width + col].y;
    const float kappa = 0.25f * ((right - left) - y_sign * (below - above));
    total[(size_t)row * width + col] += scale_weight * kappa;
}
