/* raster.cl — the bake's uv rasterization with conservative coverage on the device (docs/conventions.md
 * "Ray casting", bake rays; the NumPy reference, with the rules, is
 * normaltools/reference/bake.py rasterize_uv). Double precision, no contraction, the same
 * expressions as the reference so that both decide every texel alike.
 *
 * Texel (row, col) is the square [col, col+1] × [row, row+1] of pixel coordinates (x = u·W,
 * y = (1 − v)·H, computed on the host). A triangle covers it when the square overlaps it with
 * positive area (separating axes); the texel samples the triangle nearest to its centre (distance
 * 0 inside), the lowest index on ties, at the nearest point. Three passes, one work-item per
 * triangle walking its bounding box for the first two:
 *   raster_distance: atom_min of the distance's bits (non-negative doubles order as ulongs);
 *   raster_owner:    atomic_min of the triangle index among the pairs at that distance;
 *   raster_sample:   one work-item per texel, the owner's barycentrics recomputed.
 * Needs cl_khr_fp64 and cl_khr_int64_extended_atomics (the host falls back to NumPy without).
 */

#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL EXTENSION cl_khr_int64_extended_atomics : enable
#pragma OPENCL FP_CONTRACT OFF

#define NO_TRIANGLE 0x7fffffff

static inline double edge_term(double2 a, double2 b, double2 c)
{
    return (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
}

static inline void load_corners(__global const double *pixel, int f, double2 p[3])
{
    for (int i = 0; i < 3; i++) p[i] = (double2)(pixel[6 * f + 2 * i], pixel[6 * f + 2 * i + 1]);
}

/* Whether the texel's square overlaps the triangle; then its distance and (b1, b2). */
static int sample(const double2 p[3], double area, int col, int row, double *b1, double *b2, double *distance)
{
    const double orient = area > 0.0 ? 1.0 : -1.0;
    for (int i = 0; i < 3; i++) {
        const double2 a = p[i], b = p[(i + 1) % 3];
        const double nx = -(b.y - a.y) * orient;
        const double ny = (b.x - a.x) * orient;
        const double cx = nx > 0.0 ? col + 1.0 : (double)col;
        const double cy = ny > 0.0 ? row + 1.0 : (double)row;
        if (!((cx - a.x) * nx + (cy - a.y) * ny > 0.0)) return 0;
    }
    const double2 q = (double2)(col + 0.5, row + 0.5);
    const double w1 = edge_term(p[0], q, p[2]) / area;
    const double w2 = edge_term(p[0], p[1], q) / area;
    const double w0 = 1.0 - w1 - w2;
    if (w0 >= 0.0 && w1 >= 0.0 && w2 >= 0.0) {
        *b1 = w1;
        *b2 = w2;
        *distance = 0.0;
        return 1;
    }
    double best = INFINITY, best1 = 0.0, best2 = 0.0;
    for (int i = 0; i < 3; i++) {
        const double2 s = p[i], e = p[(i + 1) % 3];
        const double2 d = e - s;
        const double2 r = q - s;
        const double t = fmin(fmax((r.x * d.x + r.y * d.y) / fmax(d.x * d.x + d.y * d.y, 1e-300), 0.0), 1.0);
        const double2 point = s + t * d;
        const double dx = q.x - point.x, dy = q.y - point.y;
        const double dist = sqrt(dx * dx + dy * dy);
        double weight[3] = {0.0, 0.0, 0.0};
        weight[i] = 1.0 - t;
        weight[(i + 1) % 3] += t;
        if (dist < best) {
            best = dist;
            best1 = weight[1];
            best2 = weight[2];
        }
    }
    *b1 = best1;
    *b2 = best2;
    *distance = best;
    return 1;
}

static inline int4 box(const double2 p[3], int width, int height)
{
    const double xmin = fmin(p[0].x, fmin(p[1].x, p[2].x)), xmax = fmax(p[0].x, fmax(p[1].x, p[2].x));
    const double ymin = fmin(p[0].y, fmin(p[1].y, p[2].y)), ymax = fmax(p[0].y, fmax(p[1].y, p[2].y));
    return (int4)(clamp((int)floor(xmin), 0, width), clamp((int)ceil(xmax), 0, width),
                  clamp((int)floor(ymin), 0, height), clamp((int)ceil(ymax), 0, height));
}

__kernel void raster_distance(__global const double *pixel, const int count, const int width, const int height,
                              __global ulong *best)
{
    const int f = get_global_id(0);
    if (f >= count) return;
    double2 p[3];
    load_corners(pixel, f, p);
    const double area = edge_term(p[0], p[1], p[2]);
    if (!(fabs(area) > 1e-18)) return;
    const int4 b = box(p, width, height);
    for (int row = b.z; row < b.w; row++)
        for (int col = b.x; col < b.y; col++) {
            double b1, b2, distance;
            if (sample(p, area, col, row, &b1, &b2, &distance))
                atom_min(&best[row * width + col], as_ulong(distance));
        }
}

__kernel void raster_owner(__global const double *pixel, const int count, const int width, const int height,
                           __global const ulong *best, __global int *owner)
{
    const int f = get_global_id(0);
    if (f >= count) return;
    double2 p[3];
    load_corners(pixel, f, p);
    const double area = edge_term(p[0], p[1], p[2]);
    if (!(fabs(area) > 1e-18)) return;
    const int4 b = box(p, width, height);
    for (int row = b.z; row < b.w; row++)
        for (int col = b.x; col < b.y; col++) {
            double b1, b2, distance;
            if (sample(p, area, col, row, &b1, &b2, &distance) && as_ulong(distance) == best[row * width + col])
                atomic_min(&owner[row * width + col], f);
        }
}

__kernel void raster_sample(__global const double *pixel, const int width, const int height,
                            __global const int *owner, __global int *triangle, __global double *barycentric)
{
    const int col = get_global_id(0), row = get_global_id(1);
    if (col >= width || row >= height) return;
    const int k = row * width + col;
    const int f = owner[k];
    double b1 = 0.0, b2 = 0.0;
    if (f != NO_TRIANGLE) {
        double2 p[3];
        load_corners(pixel, f, p);
        double distance;
        sample(p, edge_term(p[0], p[1], p[2]), col, row, &b1, &b2, &distance);
    }
    triangle[k] = f == NO_TRIANGLE ? -1 : f;
    barycentric[2 * k] = b1;
    barycentric[2 * k + 1] = b2;
}
