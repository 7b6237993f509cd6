/* mips.cl — one level of a mip chain (docs/conventions.md, "Mipmaps of normal maps"), for any
 * number of channels per texel: 3 for normal maps, 1 for heights, roughness, AO.
 *
 * out[r][c] = sum_a sum_b row_weight[r][a] * column_weight[c][b] * in[row_index[r][a]][column_index[c][b]]
 *
 * The host builds the tap tables (normaltools/mips.py, downsample_taps): the box over 2x2 on an
 * even axis (2 taps, 1/2 each), the 3-tap polyphase box (m - i, m, i + 1)/n on an odd axis
 * n = 2m + 1, or the Kaiser-windowed sinc; the border rule is already folded into the indices, so
 * the kernel never reads outside the image. Vectors are NOT renormalized: the chain carries the
 * averages of the level-0 normals down, and their length is the spread.
 * ROW_TAPS and COLUMN_TAPS (-D) fix the loop lengths; the channel count is an argument. Dimension
 * 0 is the column, 1 the row. Texels are `channels` floats, row-major; the sums run in float, each
 * step a fused multiply-add written out (the earlier float3 kernel's `along += w * v`, which the
 * compilers contracted to fma; explicit, every device rounds alike and each channel's result does
 * not depend on how many channels there are). Three channels (normal maps) take the same fmas in
 * float3 lanes: the scalar loop's results bit for bit, at the old kernel's speed (the per-channel
 * loop re-reads each tap's index and weight, about 1.3x slower on the Kaiser filter).
 */
#include "common.h"

__kernel void downsample(__global const float *source, int source_width, int channels,
                         __global const int *row_index, __global const float *row_weight,
                         __global const int *column_index, __global const float *column_weight,
                         __global float *target)
{
    const int c = get_global_id(0);
    const int r = get_global_id(1);
    const int width = get_global_size(0);
    if (channels == 3) {  /* normal maps: the same sums, three lanes at a time */
        float3 sum = (float3)(0.0f);
        for (int a = 0; a < ROW_TAPS; ++a) {
            const __global float *row = source + (size_t)row_index[r * ROW_TAPS + a] * source_width * 3;
            float3 along = (float3)(0.0f);
            for (int b = 0; b < COLUMN_TAPS; ++b) {
                const int k = c * COLUMN_TAPS + b;
                along = fma((float3)(column_weight[k]), vload3(column_index[k], row), along);
            }
            sum = fma((float3)(row_weight[r * ROW_TAPS + a]), along, sum);
        }
        vstore3(sum, (size_t)r * width + c, target);
        return;
    }
    for (int channel = 0; channel < channels; ++channel) {
        float sum = 0.0f;
        for (int a = 0; a < ROW_TAPS; ++a) {
            const __global float *row = source + (size_t)row_index[r * ROW_TAPS + a] * source_width * channels;
            float along = 0.0f;
            for (int b = 0; b < COLUMN_TAPS; ++b) {
                const int k = c * COLUMN_TAPS + b;
                along = fma(column_weight[k], row[(size_t)column_index[k] * channels + channel], along);
            }
            sum = fma(row_weight[r * ROW_TAPS + a], along, sum);
        }
        target[((size_t)r * width + c) * channels + channel] = sum;
    }
}
