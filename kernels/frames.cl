/* frames.cl — tangent frames and vertex normals for indexed triangle meshes (docs/conventions.md,
 * "Tangent frames on meshes"; the NumPy reference is normaltools/reference/frames.py).
 *
 * Conventions: a tangent is (T, w), w = ±1, B = w·cross(N, T); tangent space +X = +u, +Y = +v,
 * +Z = N. Arrays of 3-vectors are packed (vload3/vstore3), tangents are 4-vectors (vload4).
 *
 * Lengyel's method runs as two passes, so that no two work-items ever write the same address
 * (no atomics: OpenCL 1.2 has no float atomic add, and emulating it with compare-and-swap loops
 * serializes the busy vertices and makes the sum order, hence the bits, vary from run to run):
 *   1. triangle_tangents, one work-item per triangle: Q1 = P1 − P0, Q2 = P2 − P0,
 *      (s1, t1), (s2, t2) the uv differences, d = s1 t2 − s2 t1,
 *      T = (t2 Q1 − t1 Q2)/d, B = (s1 Q2 − s2 Q1)/d, orientation = sign(d); a triangle with
 *      |d| <= DETERMINANT_TOLERANCE·(|s1 t2| + |s2 t1|) is degenerate: T = B = 0, orientation 0.
 *   2. gather_tangents, one work-item per vertex: walks the vertex's triangles in the CSR
 *      adjacency built on the host (offsets[v] .. offsets[v+1] index into `triangles`, which
 *      lists them in ascending order, the order the reference adds them; with -DWELDED vertex v
 *      walks the list of group[v], its weld representative, which holds the whole group's
 *      triangles), sums T, B and |T|,
 *      then T' = normalize(T − (N·T)N), w = sign(dot(cross(N, T'), ΣB)) (+1 for 0).
 * Failures never produce NaN: no contributing triangle (NO_CONTRIBUTION) or |T'| <=
 * PARALLEL_TOLERANCE·Σ|T| (TANGENT_PARALLEL) take the fallback frame — T = the first vector of
 * Duff et al. 2017's orthonormal basis around N, w = +1; triangles of both uv orientations at one
 * vertex set MIRRORED_UV (reported; the frame is the sum's).
 *
 * fixed_up_tangents is the notes' "tangent = up" rule, Gram–Schmidt T = normalize(up − (up·N)N),
 * or with -DFIXED_UP_CROSS the two-cross form B0 = normalize(cross(up, N)), T = cross(N, B0); w = +1.
 * Where |up × N| <= PARALLEL_TOLERANCE (N ∥ up) it flags UP_PARALLEL and uses the Duff frame.
 *
 * face_normals + gather_normals: area-weighted vertex normals, the same gather over a CSR
 * adjacency whose vertex ids may be welded (seam duplicates mapped to one vertex).
 *
 * The tolerances, the FrameStatus flags (normaltools.frame_rules.FrameStatus) and the Duff fallback
 * are in frames.h, which displacement.cl includes too. REAL is float, or double with
 * -DREAL_IS_DOUBLE.
 */

#include "frames.h"

__kernel void triangle_tangents(__global const real *positions, __global const real *uv,
                                __global const int *indices, const uint triangle_count,
                                __global real *tangent, __global real *bitangent,
                                __global char *orientation)
{
    const uint f = get_global_id(0);
    if (f >= triangle_count)
        return;
    const int i0 = indices[3 * f], i1 = indices[3 * f + 1], i2 = indices[3 * f + 2];
    const real3 p0 = vload3(i0, positions);
    const real3 q1 = vload3(i1, positions) - p0;
    const real3 q2 = vload3(i2, positions) - p0;
    const real2 w0 = vload2(i0, uv);
    const real2 d1 = vload2(i1, uv) - w0, d2 = vload2(i2, uv) - w0;
    const real s1 = d1.x, t1 = d1.y, s2 = d2.x, t2 = d2.y;
    const real determinant = s1 * t2 - s2 * t1;
    /* The comparison is false for NaN, so a non-finite determinant also counts as degenerate. */
    const int usable = fabs(determinant) > DETERMINANT_TOLERANCE * (fabs(s1 * t2) + fabs(s2 * t1));
    const real inverse = usable ? (real)1 / determinant : (real)0;
    vstore3(usable ? (t2 * q1 - t1 * q2) * inverse : (real3)(0), f, tangent);
    vstore3(usable ? (s1 * q2 - s2 * q1) * inverse : (real3)(0), f, bitangent);
    orientation[f] = usable ? (determinant > 0 ? 1 : -1) : 0;
}

/* The vertex → triangle adjacency of vertex_triangle_adjacency built on the device, in three
 * launches over the 3F corners (corner k = 3f + slot, its vertex indices[k], or weld[indices[k]]
 * with -DWELDED): count_corners counts each vertex's corners; the host turns the counts into
 * offsets; fill_corners drops each corner id into its vertex's range (in whatever order the atomics
 * give); sort_corners sorts each vertex's range ascending (insertion sort: the host uses it only
 * when every vertex has at most a few dozen corners) and turns corner ids into triangle ids, k / 3.
 * Ascending corner ids are exactly the host's stable argsort: the same list, bit for bit. */
inline int corner_vertex(__global const int *indices, __global const int *weld, const uint k)
{
#ifdef WELDED
    return weld[indices[k]];
#else
    return indices[k];
#endif
}

__kernel void count_corners(__global const int *indices, __global const int *weld, const uint corner_count,
                            __global int *counts)
{
    const uint k = get_global_id(0);
    if (k < corner_count)
        atomic_inc(&counts[corner_vertex(indices, weld, k)]);
}

__kernel void fill_corners(__global const int *indices, __global const int *weld, const uint corner_count,
                           __global const int *offsets, __global int *cursor, __global int *slots)
{
    const uint k = get_global_id(0);
    if (k >= corner_count)
        return;
    const int v = corner_vertex(indices, weld, k);
    slots[offsets[v] + atomic_inc(&cursor[v])] = (int)k;
}

__kernel void sort_corners(__global const int *offsets, const uint vertex_count, __global int *slots)
{
    const uint v = get_global_id(0);
    if (v >= vertex_count)
        return;
    const int start = offsets[v], stop = offsets[v + 1];
    for (int a = start + 1; a < stop; ++a) {
        const int key = slots[a];
        int b = a - 1;
        while (b >= start && slots[b] > key) {
            slots[b + 1] = slots[b];
            --b;
        }
        slots[b + 1] = key;
    }
    for (int a = start; a < stop; ++a)
        slots[a] /= 3;
}

__kernel void gather_tangents(__global const real *normals, __global const int *group,
                              __global const int *offsets,
                              __global const int *triangles, __global const real *tangent,
                              __global const real *bitangent, __global const char *orientation,
                              const uint vertex_count, __global real *tangents,
                              __global uchar *status)
{
    const uint v = get_global_id(0);
    if (v >= vertex_count)
        return;
    real3 tangent_sum = (real3)(0), bitangent_sum = (real3)(0);
    real magnitude_sum = 0;
    int positive = 0, negative = 0;
#ifdef WELDED
    const int g = group[v]; /* the welded group's representative lists the pooled triangles */
#else
    const int g = (int)v; /* `group` unused */
#endif
    for (int k = offsets[g]; k < offsets[g + 1]; ++k) {
        const int f = triangles[k];
        const char o = orientation[f];
        if (o == 0)
            continue; /* degenerate: contributes nothing (its T, B are 0 anyway) */
        const real3 t = vload3(f, tangent);
        tangent_sum += t;
        bitangent_sum += vload3(f, bitangent);
        magnitude_sum += length(t);
        positive += o > 0;
        negative += o < 0;
    }
    const real3 n = vload3(v, normals);
    /* Gram–Schmidt twice: a single projection of a sum nearly parallel to N leaves float
     * round-off of |ΣT|·ε along N, large relative to the short remainder. */
    real3 orthogonal = tangent_sum - dot(n, tangent_sum) * n;
    orthogonal -= dot(n, orthogonal) * n;
    const real orthogonal_length = length(orthogonal);
    uchar flags = 0;
    if (positive + negative == 0)
        flags |= STATUS_NO_CONTRIBUTION;
    else if (!(orthogonal_length > PARALLEL_TOLERANCE * magnitude_sum))
        flags |= STATUS_TANGENT_PARALLEL;
    if (positive > 0 && negative > 0)
        flags |= STATUS_MIRRORED_UV;

    real4 result;
    if (flags & (STATUS_NO_CONTRIBUTION | STATUS_TANGENT_PARALLEL)) {
        result = (real4)(duff_first_vector(n), (real)1);
    } else {
        const real3 unit = orthogonal / orthogonal_length;
        const real handedness = dot(cross(n, unit), bitangent_sum);
        result = (real4)(unit, handedness < 0 ? (real)-1 : (real)1);
    }
    vstore4(result, v, tangents);
    status[v] = flags;
}

__kernel void fixed_up_tangents(__global const real *normals, const real up_x, const real up_y,
                                const real up_z, const uint vertex_count, __global real *tangents,
                                __global uchar *status)
{
    const uint v = get_global_id(0);
    if (v >= vertex_count)
        return;
    const real3 n = vload3(v, normals);
    const real3 up = (real3)(up_x, up_y, up_z);
#ifdef FIXED_UP_CROSS
    /* B0 = normalize(up × N), T = N × B0 = up − (up·N)N, normalized. */
    const real3 b0 = cross(up, n);
    const real b0_length = length(b0);
    const int failed = !(b0_length > PARALLEL_TOLERANCE);
    const real3 candidate = cross(n, b0 / (failed ? (real)1 : b0_length));
#else
    /* Gram–Schmidt: remove from up its component along N. */
    real3 candidate = up - dot(up, n) * n;
    candidate -= dot(candidate, n) * n; /* twice, as in gather_tangents */
    const int failed = !(length(candidate) > PARALLEL_TOLERANCE);
#endif
    const real3 t = failed ? duff_first_vector(n) : candidate / length(candidate);
    vstore4((real4)(t, (real)1), v, tangents);
    status[v] = failed ? STATUS_UP_PARALLEL : 0;
}

/* Area-weighted face normal: the cross product of two edges, |.| = twice the triangle's area. */
__kernel void face_normals(__global const real *positions, __global const int *indices,
                           const uint triangle_count, __global real *face)
{
    const uint f = get_global_id(0);
    if (f >= triangle_count)
        return;
    const real3 p0 = vload3(indices[3 * f], positions);
    const real3 p1 = vload3(indices[3 * f + 1], positions);
    const real3 p2 = vload3(indices[3 * f + 2], positions);
    vstore3(cross(p1 - p0, p2 - p0), f, face);
}

/* One work-item per (welded) vertex: sum the face normals of its triangles, normalize;
 * (0, 0, 1) and valid = 0 where the sum has no length. */
__kernel void gather_normals(__global const int *offsets, __global const int *triangles,
                             __global const real *face, const uint vertex_count,
                             __global real *normals, __global uchar *valid)
{
    const uint v = get_global_id(0);
    if (v >= vertex_count)
        return;
    real3 sum = (real3)(0);
    for (int k = offsets[v]; k < offsets[v + 1]; ++k)
        sum += vload3(triangles[k], face);
    const real sum_length = length(sum);
    const int ok = sum_length > 0;
    vstore3(ok ? sum / sum_length : (real3)(0, 0, 1), v, normals);
    valid[v] = ok;
}

