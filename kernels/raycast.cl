/* raycast.cl — rays against a triangle BVH: nearest hit, and any hit (shadow rays).
 *
 * Math and conventions (DESIGN.md, "Ray casting"; normaltools/raycast/bvh.py for the layout):
 *   A ray is o + t·d with tmin < t < tmax (d need not be unit; t is in units of |d|).
 *   Node i: 8 floats (lower.xyz, a, upper.xyz, count), a and count int32 bit patterns; an inner
 *   node (count = 0) has children a and a + 1; a leaf holds BVH-order triangles a .. a+count-1,
 *   each three vertices (9 floats); triangle_ids maps them back to the caller's indices.
 *
 * Ray-triangle: the watertight test of Woop, Benthin and Wald (JCGT 2013). The ray's dominant
 * axis kz becomes z, the other two (kx, ky, swapped when d[kz] < 0 to keep the winding) x and y;
 * a shear maps the ray onto the +z axis, and the 2-D edge functions U, V, W of the sheared
 * vertices decide the hit. Two triangles sharing an edge compute that edge's function from the
 * same two sheared vertices, in the same operation order, with opposite signs, so a ray through
 * the edge is inside at least one of them: no ray slips through. Exactly zero edge functions are
 * recomputed in double (the paper's fallback) so that a ray through a vertex or an edge decides
 * consistently. Both windings count (no back-face culling). Barycentrics: U, V, W weight
 * vertices 0, 1, 2; we return (b1, b2) = (V, W)/(U+V+W), the point is (1-b1-b2)·v0 + b1·v1 + b2·v2
 * (Embree's u, v).
 *
 * Ray-box: slabs with 1/d (a zero component uses 1e30, so a ray lying in a slab plane sees the
 * slab as (0, huge) or (-huge, huge), never 0·inf = NaN) and the far distance enlarged by
 * 1 + 2γ₃ (Ize 2013), so that rounding never culls a box whose triangles the ray hits.
 *
 * Traversal: a private stack of STACK_SIZE (node, entry distance) pairs; the nearer child first,
 * and popped nodes farther than the best hit so far are skipped. ANY_HIT stops at the first hit.
 *
 * Contraction into fma is off: fma(a, b, -c*d) is not the exact negative of fma(c, d, -a*b), and
 * the shared-edge argument above needs the two triangles' edge functions to be exact negatives.
 */
#pragma OPENCL FP_CONTRACT OFF

#ifdef cl_khr_fp64
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#define HAVE_DOUBLE 1
#endif

#ifndef STACK_SIZE
#define STACK_SIZE 64
#endif

#define BOX_SLACK 1.00000036f /* 1 + 2·γ₃, γ₃ = 3ε/(1 − 3ε), ε = 2⁻²⁴ */

typedef struct {
    float3 origin;
    float3 inv_dir;
    uint4 axes;     /* (kx, ky, kz, 3): the permutation that makes the dominant axis z */
    float3 shear;   /* (Sx, Sy, Sz) */
} ray_t;

/* (v[kx], v[ky], v[kz]); written with selects: PoCL miscompiles shuffle() with a run-time mask. */
static float3 permute(float3 v, uint4 axes)
{
    float c[3] = {v.x, v.y, v.z};
    return (float3)(c[axes.x], c[axes.y], c[axes.z]);
}

static ray_t make_ray(float3 origin, float3 direction)
{
    ray_t ray;
    ray.origin = origin;
    ray.inv_dir = (float3)(direction.x != 0.0f ? 1.0f / direction.x : 1e30f,
                           direction.y != 0.0f ? 1.0f / direction.y : 1e30f,
                           direction.z != 0.0f ? 1.0f / direction.z : 1e30f);
    float3 a = fabs(direction);
    /* dominant axis; ties go to the earlier axis (x, then y) */
    uint kz = (a.x >= a.y && a.x >= a.z) ? 0u : (a.y >= a.z ? 1u : 2u);
    uint kx = (kz + 1u) % 3u, ky = (kx + 1u) % 3u;
    float dz = kz == 0u ? direction.x : (kz == 1u ? direction.y : direction.z);
    if (dz < 0.0f) { uint swap = kx; kx = ky; ky = swap; }
    ray.axes = (uint4)(kx, ky, kz, 3u);
    float3 d = permute(direction, ray.axes);
    ray.shear = (float3)(d.x / d.z, d.y / d.z, 1.0f / d.z);
    return ray;
}

/* Entry distance of the ray into the box, or +inf where it misses it within (tmin, tmax). */
static float box_entry(const ray_t *ray, float3 lower, float3 upper, float tmin, float tmax)
{
    float3 t0 = (lower - ray->origin) * ray->inv_dir;
    float3 t1 = (upper - ray->origin) * ray->inv_dir;
    float3 near = fmin(t0, t1), far = fmax(t0, t1);
    float enter = fmax(fmax(near.x, near.y), fmax(near.z, tmin));
    float leave = fmin(fmin(far.x, far.y), far.z) * BOX_SLACK;
    return enter <= fmin(leave, tmax) ? enter : INFINITY;
}

/* Woop-Benthin-Wald: on a hit with tmin < t < *best_t, update *best_t and the barycentrics. */
static bool hit_triangle(const ray_t *ray, __global const float *vertices, int k, float tmin,
                         float *best_t, float *b1, float *b2)
{
    float3 A = permute(vload3(3 * k, vertices) - ray->origin, ray->axes);
    float3 B = permute(vload3(3 * k + 1, vertices) - ray->origin, ray->axes);
    float3 C = permute(vload3(3 * k + 2, vertices) - ray->origin, ray->axes);
    float3 S = ray->shear;
    float Ax = A.x - S.x * A.z, Ay = A.y - S.y * A.z;
    float Bx = B.x - S.x * B.z, By = B.y - S.y * B.z;
    float Cx = C.x - S.x * C.z, Cy = C.y - S.y * C.z;
    float U = Cx * By - Cy * Bx;
    float V = Ax * Cy - Ay * Cx;
    float W = Bx * Ay - By * Ax;
#ifdef HAVE_DOUBLE
    if (U == 0.0f || V == 0.0f || W == 0.0f) {
        U = (float)((double)Cx * (double)By - (double)Cy * (double)Bx);
        V = (float)((double)Ax * (double)Cy - (double)Ay * (double)Cx);
        W = (float)((double)Bx * (double)Ay - (double)By * (double)Ax);
    }
#endif
    if ((U < 0.0f || V < 0.0f || W < 0.0f) && (U > 0.0f || V > 0.0f || W > 0.0f))
        return false;
    float det = U + V + W;
    if (det == 0.0f)
        return false;
    float T = U * (S.z * A.z) + V * (S.z * B.z) + W * (S.z * C.z);
    float t = T / det;
    if (!(t > tmin && t < *best_t))
        return false;
    *best_t = t;
    *b1 = V / det;
    *b2 = W / det;
    return true;
}

/* Walk the tree; returns the BVH-order index of the nearest (or, ANY, some) hit, or -1. */
static int traverse(const ray_t *ray, __global const float *nodes, __global const float *vertices,
                    float tmin, float tmax, int any, float *t, float *b1, float *b2)
{
    int stack_node[STACK_SIZE];
    float stack_entry[STACK_SIZE];
    int sp = 0;
    int found = -1;
    float best = tmax;
    int node = 0;
    float8 root = vload8(0, nodes);
    if (box_entry(ray, root.s012, root.s456, tmin, best) == INFINITY)
        return -1;
    for (;;) {
        float8 n = vload8(node, nodes);
        int a = as_int(n.s3), count = as_int(n.s7);
        if (count > 0) {
            for (int k = a; k < a + count; ++k) {
                if (hit_triangle(ray, vertices, k, tmin, &best, b1, b2)) {
                    found = k;
                    if (any) { *t = best; return found; }
                }
            }
        } else {
            float8 left = vload8(a, nodes), right = vload8(a + 1, nodes);
            float el = box_entry(ray, left.s012, left.s456, tmin, best);
            float er = box_entry(ray, right.s012, right.s456, tmin, best);
            if (el != INFINITY && er != INFINITY) {
                int near = el <= er ? a : a + 1;
                stack_node[sp] = el <= er ? a + 1 : a;
                stack_entry[sp] = fmax(el, er);
                ++sp; /* depth is bounded by the builder (MAX_DEPTH < STACK_SIZE) */
                node = near;
                continue;
            }
            if (el != INFINITY) { node = a; continue; }
            if (er != INFINITY) { node = a + 1; continue; }
        }
        /* pop the next node still nearer than the best hit */
        for (;;) {
            if (sp == 0) { *t = best; return found; }
            --sp;
            if (stack_entry[sp] <= best) break;
        }
        node = stack_node[sp];
    }
}

/* Nearest hit per ray: t (-1 on a miss), caller's triangle index (-1), barycentrics (b1, b2). */
__kernel void cast_nearest(__global const float *nodes, __global const float *vertices,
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
    int k = traverse(&ray, nodes, vertices, tmin, tmax_per_ray[i], 0, &t, &b1, &b2);
    out_t[i] = k >= 0 ? t : -1.0f;
    out_triangle[i] = k >= 0 ? triangle_ids[k] : -1;
    vstore2(k >= 0 ? (float2)(b1, b2) : (float2)(0.0f, 0.0f), i, out_barycentric);
}

/* Whether anything lies on each ray within (tmin, tmax): 1 occluded, 0 free. */
__kernel void cast_any(__global const float *nodes, __global const float *vertices,
                       __global const float *origins, __global const float *directions,
                       __global const float *tmax_per_ray, const float tmin, const int count,
                       __global uchar *out_occluded)
{
    int i = get_global_id(0);
    if (i >= count)
        return;
    ray_t ray = make_ray(vload3(i, origins), vload3(i, directions));
    float t, b1, b2;
    out_occluded[i] = traverse(&ray, nodes, vertices, tmin, tmax_per_ray[i], 1, &t, &b1, &b2) >= 0;
}
