/* raycast.h — the ray caster's traversal, written once: the ray set-up, the watertight triangle
 * test and the walk of the four-wide BVH. raycast.cl's casts and occlusion.cl's ambient-occlusion
 * and thickness rays include it (STYLE §14: one ray caster).
 *
 * Math and conventions (docs/conventions.md, "Ray casting"; normaltools/raycast/bvh.py for the layout):
 *   A ray is o + t·d with tmin < t < tmax (d need not be unit; t is in units of |d|).
 *   Wide node i: 32 floats, the boxes of its four children as float4 per coordinate (lower.x,
 *   lower.y, lower.z, upper.x, upper.y, upper.z), then four int32 items: >= 0 a wide node,
 *   EMPTY_SLOT unused, else a leaf -1 - (first*32 + count) of BVH-order triangles, each three
 *   vertices (9 floats); triangle_ids maps them back to the caller's indices.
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
 * Traversal: a private stack of STACK_SIZE (item, entry distance) pairs, nearest child first
 * (a small stack is measurably faster on PoCL: the host sizes it to the tree);
 * popped entries farther than the best hit so far are skipped. Any-hit stops at the first hit
 * and takes the children unsorted (traverse says why).
 *
 * Contraction into fma is off: fma(a, b, -c*d) is not the exact negative of fma(c, d, -a*b), and
 * the shared-edge argument above needs the two triangles' edge functions to be exact negatives.
 * The pragma is here, with the test it protects, so every program that includes it has it.
 *
 * Options: STACK_SIZE (the host passes BVH.stack_size).
 */
#ifndef NORMALTOOLS_RAYCAST_H
#define NORMALTOOLS_RAYCAST_H

#pragma OPENCL FP_CONTRACT OFF

#ifdef cl_khr_fp64
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#define HAVE_DOUBLE 1
#endif

#ifndef STACK_SIZE
#define STACK_SIZE 192 /* 3 waiting siblings per level of a tree at most 60 deep, + 1; the host
                          passes 3·depth + 1 of the actual tree (BVH.stack_size) */
#endif

/* The casts' attribute: scalar code per work-item (raycast.cl's header comment, "One ray per
 * work-item", says why and what it measured). */
#define SCALAR_WORK_ITEMS __attribute__((vec_type_hint(float4)))

#define BOX_SLACK 1.00000036f /* 1 + 2·γ₃, γ₃ = 3ε/(1 − 3ε), ε = 2⁻²⁴ */
#define EMPTY_SLOT (-2147483647 - 1) /* bvh.EMPTY: an unused child slot */

typedef struct {
    float3 origin;
    float3 inv_dir;
    uint4 axes;     /* (kx, ky, kz, 3): the permutation that makes the dominant axis z */
    float3 shear;   /* (Sx, Sy, Sz) */
    float3 permuted_origin; /* (o[kx], o[ky], o[kz]) */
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
    ray.permuted_origin = permute(origin, ray.axes);
    return ray;
}

/* Woop-Benthin-Wald: on a hit with tmin < t < *best_t, update *best_t and the barycentrics. */
static bool hit_triangle(const ray_t *ray, __global const float *vertices, int k, float tmin,
                         float *best_t, float *b1, float *b2)
{
    /* the vertices' coordinates in the ray's permuted order, read straight from global memory */
    __global const float *v = vertices + 9 * k;
    uint4 a = ray->axes;
    float3 o = ray->permuted_origin;
    float3 A = (float3)(v[a.x], v[a.y], v[a.z]) - o;
    float3 B = (float3)(v[3 + a.x], v[3 + a.y], v[3 + a.z]) - o;
    float3 C = (float3)(v[6 + a.x], v[6 + a.y], v[6 + a.z]) - o;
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

/* Walk the four-wide tree; returns the BVH-order index of the nearest (or, ANY, some) hit, or -1.
 * A wide node holds its four children's boxes as float4 per coordinate, so one node visit is
 * one float4 slab test; hit children are pushed farthest first, so the nearest is popped next,
 * and popped entries farther than the best hit so far are skipped. Leaves go on the stack too
 * (item < 0) and are tested when popped. */
static int traverse(const ray_t *ray, __global const float *nodes, __global const float *vertices,
                    float tmin, float tmax, int any, float *t, float *b1, float *b2)
{
    int stack_item[STACK_SIZE];
    float stack_entry[STACK_SIZE];
    int sp = 0;
    int found = -1;
    float best = tmax;
    float4 ox = (float4)(ray->origin.x), oy = (float4)(ray->origin.y), oz = (float4)(ray->origin.z);
    float4 ix = (float4)(ray->inv_dir.x), iy = (float4)(ray->inv_dir.y), iz = (float4)(ray->inv_dir.z);
    stack_item[sp] = 0;
    stack_entry[sp] = tmin;
    ++sp;
    while (sp > 0) {
        --sp;
        if (stack_entry[sp] > best)
            continue;
        int item = stack_item[sp];
        if (item < 0) {
            int code = -1 - item;
            int first = code >> 5, count = code & 31;
            for (int k = first; k < first + count; ++k) {
                if (hit_triangle(ray, vertices, k, tmin, &best, b1, b2)) {
                    found = k;
                    if (any) { *t = best; return found; }
                }
            }
            continue;
        }
        __global const float *node = nodes + 32 * item;
        float4 tx0 = (vload4(0, node) - ox) * ix, tx1 = (vload4(3, node) - ox) * ix;
        float4 ty0 = (vload4(1, node) - oy) * iy, ty1 = (vload4(4, node) - oy) * iy;
        float4 tz0 = (vload4(2, node) - oz) * iz, tz1 = (vload4(5, node) - oz) * iz;
        float4 enter = fmax(fmax(fmin(tx0, tx1), fmin(ty0, ty1)), fmax(fmin(tz0, tz1), (float4)(tmin)));
        float4 leave = fmin(fmin(fmax(tx0, tx1), fmax(ty0, ty1)), fmax(tz0, tz1)) * BOX_SLACK;
        int4 children = as_int4(vload4(6, node));
        int4 hit = (enter <= fmin(leave, (float4)(best))) & (children != (int4)(EMPTY_SLOT));
        /* Sort the four (entry, child) pairs by entry, misses as +inf, with a 5-comparator network
         * in registers, then push the hits farthest first so that the nearest is popped next.
         * Any-hit rays skip the sort and take the children in slot order: any hit ends them, so
         * the order changes only the work, and most of them (AO, shadow rays) find nothing and
         * visit every box they cross whatever the order; the network's data-dependent branches
         * are then pure cost. AO rays of 16,384 points on the 1M-triangle displaced torus, one
         * worker thread of Intel's CPU runtime, three alternating pairs: 1.78-1.81 M rays per
         * CPU second unsorted against 1.52-1.76 sorted (load 3.4-3.7). */
        float4 e = select((float4)(INFINITY), enter, hit);
        float e0 = e.x, e1 = e.y, e2 = e.z, e3 = e.w;
        int c0 = children.x, c1 = children.y, c2 = children.z, c3 = children.w;
        if (!any) {
#define SORT2(ea, ca, eb, cb) if (eb < ea) { float te = ea; ea = eb; eb = te; int tc = ca; ca = cb; cb = tc; }
            SORT2(e0, c0, e1, c1) SORT2(e2, c2, e3, c3) SORT2(e0, c0, e2, c2) SORT2(e1, c1, e3, c3)
            SORT2(e1, c1, e2, c2)
#undef SORT2
        }
        /* at most 3 siblings wait per level: STACK_SIZE suffices */
        if (e3 != INFINITY) { stack_item[sp] = c3; stack_entry[sp] = e3; ++sp; }
        if (e2 != INFINITY) { stack_item[sp] = c2; stack_entry[sp] = e2; ++sp; }
        if (e1 != INFINITY) { stack_item[sp] = c1; stack_entry[sp] = e1; ++sp; }
        if (e0 != INFINITY) { stack_item[sp] = c0; stack_entry[sp] = e0; ++sp; }
    }
    *t = best;
    return found;
}

#endif /* NORMALTOOLS_RAYCAST_H */
