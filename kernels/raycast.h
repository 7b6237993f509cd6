/* raycast.h — the ray caster's traversal, written once: the ray set-up, the watertight triangle
 * test and the walk of the eight-wide BVH. raycast.cl's casts and occlusion.cl's ambient-occlusion
 * and thickness rays include it (STYLE §14: one ray caster).
 *
 * Math and conventions (docs/conventions.md, "Ray casting"; normaltools/raycast/bvh.py for the layout):
 *   A ray is o + t·d with tmin < t < tmax (d need not be unit; t is in units of |d|).
 *   Wide node i: NODE_FLOATS = 64 floats, the boxes of its eight children as float8 per
 *   coordinate (lower.x, lower.y, lower.z, upper.x, upper.y, upper.z), then eight int32 items
 *   (and 8 unused floats): >= 0 a wide node,
 *   EMPTY_SLOT unused, else a leaf -1 - (first*32 + count) of count <= 16 triangles held by the
 *   Triangle4 blocks first, first + 1, .., four triangles a block (bvh.block_leaf_nodes).
 *   Triangle4 block (BLOCK_FLOATS = 40 floats, Embree's layout): row 3·m + c (vertex m = 0..2,
 *   axis c = x, y, z) holds that coordinate of the four triangles as a float4, then four int32
 *   BVH-order triangle indices; the last block of a leaf is padded (lanes >= count are masked;
 *   their index is -1). triangle_ids maps BVH-order indices back to the caller's.
 *
 * Ray-triangle: the watertight test of Woop, Benthin and Wald (JCGT 2013), four triangles at once
 * (hit_block: the same operations lane by lane, so each lane's bits are those of the scalar
 * test). The ray's dominant axis kz becomes z, the other two (kx, ky, swapped when d[kz] < 0 to
 * keep the winding) x and y;
 * a shear maps the ray onto the +z axis, and the 2-D edge functions U, V, W of the sheared
 * vertices decide the hit. Two triangles sharing an edge compute that edge's function from the
 * same two sheared vertices, in the same operation order, with opposite signs, so a ray through
 * the edge is inside at least one of them: no ray slips through. Exactly zero edge functions are
 * recomputed in double (the paper's fallback; per lane, only where a lane needs it) so that a ray
 * through a vertex or an edge decides consistently. Both windings count (no back-face culling).
 * Barycentrics: U, V, W weight vertices 0, 1, 2; we return (b1, b2) = (V, W)/(U+V+W), the point is (1-b1-b2)·v0 + b1·v1 + b2·v2
 * (Embree's u, v).
 *
 * Ray-box: slabs with 1/d (a zero component uses 1e30, so a ray lying in a slab plane sees the
 * slab as (0, huge) or (-huge, huge), never 0·inf = NaN) and the far distance enlarged by
 * 1 + 2γ₃ (Ize 2013), so that rounding never culls a box whose triangles the ray hits.
 *
 * Traversal: a private stack of STACK_SIZE (item, entry distance) pairs, nearest child first
 * (a small stack is measurably faster: the host sizes it to the tree);
 * popped entries farther than the best hit so far are skipped; a leaf's blocks are tested in
 * order, each keeping its nearest lane only when nearer than the best so far, so the nearest hit
 * is the one a loop over the triangles in BVH order finds (ties to the first). Any-hit stops at
 * the first block with a hit and takes the children unsorted (traverse says why).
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
#define STACK_SIZE 448 /* 7 waiting siblings per level of a tree at most 62 deep, + 1; the host
                          passes 7·depth + 1 of the actual tree, rounded up (BVH.stack_size) */
#endif

/* The casts' attribute: scalar code per work-item (raycast.cl's header comment, "One ray per
 * work-item", says why and what it measured). */
#define SCALAR_WORK_ITEMS __attribute__((vec_type_hint(float8)))

#define BOX_SLACK 1.00000036f /* 1 + 2·γ₃, γ₃ = 3ε/(1 − 3ε), ε = 2⁻²⁴ */
#define EMPTY_SLOT (-2147483647 - 1) /* bvh.EMPTY: an unused child slot */
#define BLOCK_FLOATS 40 /* bvh.BLOCK_FLOATS: one Triangle4 block */
#define NODE_FLOATS 64  /* bvh.NODE_FLOATS: one eight-wide node */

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

/* Woop-Benthin-Wald against the four triangles of one Triangle4 block (lanes 0 .. count-1 real,
 * the rest padding): each lane runs the scalar test's IEEE operations in the same order (float4
 * operations are lane-wise and contraction is off), so a lane decides and computes as the test of
 * its triangle alone would, bit for bit. Returns the lane of the nearest hit with tmin < t <
 * *best_t — the smallest t, on ties the lowest lane (the first in BVH order, as a loop over the
 * triangles that keeps a hit only when t < best would) — updating *best_t and the barycentrics;
 * -1 when no lane hits. */
static int hit_block(const ray_t *ray, __global const float *block, int count, float tmin,
                     float *best_t, float *b1, float *b2)
{
    /* the four triangles' coordinates in the ray's permuted order: row 3·vertex + axis */
    uint4 a = ray->axes;
    float4 ox = (float4)(ray->permuted_origin.x), oy = (float4)(ray->permuted_origin.y);
    float4 oz = (float4)(ray->permuted_origin.z);
    float4 Sx = (float4)(ray->shear.x), Sy = (float4)(ray->shear.y), Sz = (float4)(ray->shear.z);
    float4 Az = vload4(a.z, block) - oz, Bz = vload4(3 + a.z, block) - oz, Cz = vload4(6 + a.z, block) - oz;
    float4 Ax = (vload4(a.x, block) - ox) - Sx * Az, Ay = (vload4(a.y, block) - oy) - Sy * Az;
    float4 Bx = (vload4(3 + a.x, block) - ox) - Sx * Bz, By = (vload4(3 + a.y, block) - oy) - Sy * Bz;
    float4 Cx = (vload4(6 + a.x, block) - ox) - Sx * Cz, Cy = (vload4(6 + a.y, block) - oy) - Sy * Cz;
    float4 U = Cx * By - Cy * Bx;
    float4 V = Ax * Cy - Ay * Cx;
    float4 W = Bx * Ay - By * Ax;
    int4 real = (int4)(0, 1, 2, 3) < (int4)(count);
#ifdef HAVE_DOUBLE
    /* the paper's fallback, per lane: where an edge function is exactly zero, all three again in
     * double (rare: only when some lane needs it) */
    int4 redo = real & ((U == 0.0f) | (V == 0.0f) | (W == 0.0f));
    if (any(redo)) {
        double4 dAx = convert_double4(Ax), dAy = convert_double4(Ay), dBx = convert_double4(Bx);
        double4 dBy = convert_double4(By), dCx = convert_double4(Cx), dCy = convert_double4(Cy);
        U = select(U, convert_float4(dCx * dBy - dCy * dBx), redo);
        V = select(V, convert_float4(dAx * dCy - dAy * dCx), redo);
        W = select(W, convert_float4(dBx * dAy - dBy * dAx), redo);
    }
#endif
    /* lane masks are -1 (true) or 0, so ~ is their negation */
    int4 inside = ~(((U < 0.0f) | (V < 0.0f) | (W < 0.0f)) & ((U > 0.0f) | (V > 0.0f) | (W > 0.0f)));
    float4 det = U + V + W;
    float4 T = U * (Sz * Az) + V * (Sz * Bz) + W * (Sz * Cz);
    float4 t = T / det;
    int4 hit = real & inside & (det != 0.0f) & (t > (float4)(tmin)) & (t < (float4)(*best_t));
    if (!any(hit))
        return -1;
    float4 nearest = select((float4)(INFINITY), t, hit); /* a hit's t < *best_t: finite */
    float m = fmin(fmin(nearest.x, nearest.y), fmin(nearest.z, nearest.w));
    int lane = nearest.x == m ? 0 : (nearest.y == m ? 1 : (nearest.z == m ? 2 : 3));
    float lanes_v[4], lanes_w[4], lanes_det[4];
    vstore4(V, 0, lanes_v);
    vstore4(W, 0, lanes_w);
    vstore4(det, 0, lanes_det);
    *best_t = m;
    *b1 = lanes_v[lane] / lanes_det[lane];
    *b2 = lanes_w[lane] / lanes_det[lane];
    return lane;
}

/* Walk the eight-wide tree; returns the BVH-order index of the nearest (or, ANY, some) hit, or -1.
 * A wide node holds its eight children's boxes as float8 per coordinate, so one node visit is
 * one float8 slab test; hit children are pushed farthest first, so the nearest is popped next,
 * and popped entries farther than the best hit so far are skipped. Leaves go on the stack too
 * (item < 0) and are tested when popped, a Triangle4 block at a time. */
static int traverse(const ray_t *ray, __global const float *nodes, __global const float *blocks,
                    float tmin, float tmax, int any, float *t, float *b1, float *b2)
{
    int stack_item[STACK_SIZE];
    float stack_entry[STACK_SIZE];
    int sp = 0;
    int found = -1;
    float best = tmax;
    float8 ox = (float8)(ray->origin.x), oy = (float8)(ray->origin.y), oz = (float8)(ray->origin.z);
    float8 ix = (float8)(ray->inv_dir.x), iy = (float8)(ray->inv_dir.y), iz = (float8)(ray->inv_dir.z);
    stack_item[sp] = 0;
    stack_entry[sp] = tmin;
    ++sp;
    while (sp > 0) {
        --sp;
        if (stack_entry[sp] > best)
            continue;
        int item = stack_item[sp];
        if (item < 0) {
            /* blocks first .. of the leaf's count triangles, four a block, in BVH order */
            int code = -1 - item;
            __global const float *block = blocks + BLOCK_FLOATS * (code >> 5);
            for (int count = code & 31; count > 0; count -= 4, block += BLOCK_FLOATS) {
                int lane = hit_block(ray, block, count, tmin, &best, b1, b2);
                if (lane >= 0) {
                    found = as_int(block[36 + lane]);
                    if (any) { *t = best; return found; }
                }
            }
            continue;
        }
        __global const float *node = nodes + NODE_FLOATS * item;
        float8 tx0 = (vload8(0, node) - ox) * ix, tx1 = (vload8(3, node) - ox) * ix;
        float8 ty0 = (vload8(1, node) - oy) * iy, ty1 = (vload8(4, node) - oy) * iy;
        float8 tz0 = (vload8(2, node) - oz) * iz, tz1 = (vload8(5, node) - oz) * iz;
        float8 enter = fmax(fmax(fmin(tx0, tx1), fmin(ty0, ty1)), fmax(fmin(tz0, tz1), (float8)(tmin)));
        float8 leave = fmin(fmin(fmax(tx0, tx1), fmax(ty0, ty1)), fmax(tz0, tz1)) * BOX_SLACK;
        int8 children = as_int8(vload8(6, node));
        int8 hit = (enter <= fmin(leave, (float8)(best))) & (children != (int8)(EMPTY_SLOT));
        float e[8];
        int c[8];
        vstore8(select((float8)(INFINITY), enter, hit), 0, e);
        vstore8(children, 0, c);
        /* at most 7 siblings wait per level: STACK_SIZE suffices. Any-hit rays push the hit
         * children in slot order, unsorted: any hit ends them, so the order changes only the
         * work, and most of them (AO, shadow rays) find nothing and visit every box they cross
         * whatever the order. (Measured on the four-wide tree: AO rays of 16,384 points on the
         * 1M-triangle displaced torus, one worker thread of Intel's CPU runtime, three alternating
         * pairs: 1.78-1.81 M rays per CPU second unsorted against 1.52-1.76 sorted, load 3.4-3.7.) */
        if (any) {
            for (int k = 7; k >= 0; --k)
                if (e[k] != INFINITY) { stack_item[sp] = c[k]; stack_entry[sp] = e[k]; ++sp; }
            continue;
        }
        /* Nearest hit: each hit child is inserted into the run of this node's entries on the
         * stack, kept sorted farthest first, so the nearest is popped next. */
        int base = sp;
        for (int k = 0; k < 8; ++k) {
            float ek = e[k];
            if (ek == INFINITY)
                continue;
            int j = sp;
            while (j > base && stack_entry[j - 1] < ek) {
                stack_entry[j] = stack_entry[j - 1];
                stack_item[j] = stack_item[j - 1];
                --j;
            }
            stack_entry[j] = ek;
            stack_item[j] = c[k];
            ++sp;
        }
    }
    *t = best;
    return found;
}

#endif /* NORMALTOOLS_RAYCAST_H */
