/* inspect.cl — the per-texel step of `normaltools inspect`: the curl terms of the slope field
 * (docs/conventions.md, "Reading a normal map").
 *
 * Read as OpenGL, p = −n.x/n.z and q = +n.y/n.z. With central differences a = ∂p/∂row and
 * b = ∂q/∂col; the host sums (a − b)² (the curl under the OpenGL reading) and (a + b)² (DirectX:
 * q flips sign). A height-derived map has ≈ zero curl under its own reading.
 * A texel is used only when its four neighbours have n.z > MIN_Z·|n| (slope < 10) and opposite
 * neighbours are less than 45° apart (JUMP_COSINE: no UV-island border between them); border
 * texels and masked texels write a = b = 0, valid = 0.
 *
 * curl_energies does the same per row and writes the row's sums instead of the planes:
 * ((a − b)², (a + b)², a² + b², texels used), accumulated in `real` (double where the device has
 * it), so the host never holds the three planes of a large map.
 */
#include "common.h"
#define MIN_Z 0.1f
#define JUMP_COSINE 0.70710678f

inline float3 load_normal(__global const float *normals, int row, int col, int width)
{
    return vload3(row * width + col, normals);
}

inline int steep(float3 n) { return !(n.z > MIN_Z * length(n)); }

/* a and b of one texel; returns whether it is used */
inline int curl_at(__global const float *normals, int row, int col, int width, int height, float *a, float *b)
{
    *a = 0.0f;
    *b = 0.0f;
    if (row == 0 || col == 0 || row == height - 1 || col == width - 1)
        return 0;
    const float3 up = load_normal(normals, row - 1, col, width), down = load_normal(normals, row + 1, col, width);
    const float3 left = load_normal(normals, row, col - 1, width), right = load_normal(normals, row, col + 1, width);
    if (steep(up) || steep(down) || steep(left) || steep(right))
        return 0;
    if (dot(normalize(up), normalize(down)) < JUMP_COSINE || dot(normalize(left), normalize(right)) < JUMP_COSINE)
        return 0;
    *a = 0.5f * (-down.x / down.z + up.x / up.z);
    *b = 0.5f * (right.y / right.z - left.y / left.z);
    return 1;
}

__kernel void curl_energies(__global const float *normals, const int width, const int height,
                            __global real4 *sums)
{
    const int row = get_global_id(0);
    if (row >= height)
        return;
    real4 sum = (real4)(0, 0, 0, 0);
    for (int col = 0; col < width; ++col) {
        float a, b;
        if (curl_at(normals, row, col, width, height, &a, &b)) {
            const real ra = a, rb = b;
            sum += (real4)((ra - rb) * (ra - rb), (ra + rb) * (ra + rb), ra * ra + rb * rb, 1);
        }
    }
    sums[row] = sum;
}

__kernel void curl_terms(__global const float *normals, const int width, const int height,
                         __global float *a, __global float *b, __global uchar *valid)
{
    const int col = get_global_id(0), row = get_global_id(1);
    if (col >= width || row >= height)
        return;
    const int i = row * width + col;
    float ai, bi;
    valid[i] = (uchar)curl_at(normals, row, col, width, height, &ai, &bi);
    a[i] = ai;
    b[i] = bi;
}
