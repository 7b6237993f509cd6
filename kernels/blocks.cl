/* blocks.cl — BC5 encoder for normal maps and BC4 encoder for one scalar channel (UNORM, or SNORM
 * with -DSIGNED), one 4x4 block per work item. The algorithm is normaltools/reference/blocks/encode.py,
 * step for step, so that the two produce the same bytes (the tests check it):
 *
 *   targets t = (v + 1) * 127.5 in [0, 255] (SNORM: 127 v in [-127, 127]) per channel;
 *   weights w = 1 + v^2 / max(z, 0.1)^2, the first-order growth of the rebuilt normal's error;
 *   hi = ceil(max t), lo = floor(min t); endpoints a >= b (r0 = a, r1 = b: the 8-value palette
 *   a, b, ((7-k) a + k b) / 7, or a constant when a = b);
 *   the centre: (hi, lo) or its weighted least-squares refit, whichever is better;
 *   SECOND_REFIT (fast, RADIUS 0): the centre's own refit, kept if better, and no search;
 *   RADIUS r: the best of every (centre + i, centre + j), |i|, |j| <= r, by the separable
 *   weighted error;
 *   JOINT: per channel the searched pair or the range pair (hi, lo), whichever of the four
 *   combinations has the lower total d^2 = |n - rebuild(x, y)|^2 over the block;
 *   every quality then takes each texel's (x index, y index) pair minimizing d^2 among each
 *   channel's three nearest entries (fast: for its twice refitted centre);
 *   POLISH (best): one step per channel, x then y: of the four moves of one endpoint by +-1, the
 *   one with the lowest total d^2 below the current, with the other channel's indices fixed.
 *
 * Ties go to the first candidate in loop order, as NumPy's argmin and the reference's strict <.
 * Sums over a block's 16 texels use NumPy's pairwise order (8 partial sums, then a tree) and
 * FP_CONTRACT is off, so the float32 results match the reference's to the bit on IEEE devices.
 * Input: float normals, 3 per texel, row-major (H, W); texels past the image repeat the edge.
 * Output: 16 bytes per block: the x BC4 block (r0, r1, 48 bits of indices, texel i = 4 row + col
 * at bit 3i), then the y block. Dimension 0 is the block column, 1 the block row.
 *
 * encode_bc4 is one such channel alone, for heights, roughness, AO (encode.py's encode_bc4): the
 * value v (UNORM in [0, 1], SNORM in [-1, 1], clamped) has target t = 255 v (SNORM 127 v), every
 * weight is 1 (the value's own error, no angle), endpoints() at SCALAR_RADIUS (its own: BC4 has
 * no polish to follow its search), each texel's nearest entry.
 * Input: one float per texel, row-major; output: 8 bytes per block.
 */
#pragma OPENCL FP_CONTRACT OFF
#include "common.h"

#if !defined(RADIUS) || !defined(SCALAR_RADIUS)
#error "blocks.cl needs RADIUS (BC5's search) and SCALAR_RADIUS (BC4's): encoder.kernel_options"
#endif

#ifdef SIGNED
#define SCALAR_LOW (-1.0f)
#define SCALAR_SCALE 127.0f
#define CODE_LOW (-127.0f)
#define CODE_HIGH 127.0f
#define CODE_SCALE 127.0f
#define CODE_OFFSET 0.0f
#define DECODE(p) ((p) / 127.0f)
#else
#define SCALAR_LOW 0.0f
#define SCALAR_SCALE 255.0f
#define CODE_LOW 0.0f
#define CODE_HIGH 255.0f
#define CODE_SCALE 127.5f
#define CODE_OFFSET 127.5f
#define DECODE(p) RANGE_EXPAND((p) / 255.0f)
#endif

/* NumPy's pairwise sum of 16 floats: r[j] = a[j] + a[j + 8], then ((r0+r1)+(r2+r3))+((r4+r5)+(r6+r7)). */
static float sum16(const float *a)
{
    float r[8];
    for (int j = 0; j < 8; ++j)
        r[j] = a[j] + a[j + 8];
    return ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
}

static void palette(float a, float b, float *p)
{
    p[0] = a;
    p[1] = b;
    for (int k = 1; k <= 6; ++k)
        p[k + 1] = ((7.0f - (float)k) * a + (float)k * b) / 7.0f;
}

static void decoded_palette(float a, float b, float *p)
{
    palette(a, b, p);
    for (int k = 0; k < 8; ++k)
        p[k] = DECODE(p[k]);
}

static int nearest(float t, const float *p, float *distance)
{
    int index = 0;
    float best = (t - p[0]) * (t - p[0]);
    for (int k = 1; k < 8; ++k) {
        const float d = (t - p[k]) * (t - p[k]);
        if (d < best) {
            best = d;
            index = k;
        }
    }
    *distance = best;
    return index;
}

static float weighted_error(const float *t, const float *w, float a, float b)
{
    float p[8], e[16], d;
    palette(a, b, p);
    for (int i = 0; i < 16; ++i) {
        nearest(t[i], p, &d);
        e[i] = w[i] * d;
    }
    return sum16(e);
}

/* |n - rebuild(X, Y)|^2, the rebuilt normal normalized where X^2 + Y^2 > 1. */
static float distance2(float3 n, float X, float Y)
{
    const float s = X * X + Y * Y;
    float dx, dy, dz;
    if (s < 1.0f) {
        const float Z = sqrt(fmax(1.0f - s, 0.0f));
        dx = n.x - X;
        dy = n.y - Y;
        dz = n.z - Z;
    } else {
        const float r = 1.0f / sqrt(fmax(s, 1.0f));
        dx = n.x - X * r;
        dy = n.y - Y * r;
        dz = n.z;
    }
    return dx * dx + dy * dy + dz * dz;
}

/* One weighted least-squares refit of (a, b) for the nearest indices of (a, b), rounded and clamped;
 * kept where its weighted error is lower. */
static void refit(const float *t, const float *w, float *a, float *b)
{
    float p[8], d, saa[16], sab[16], sbb[16], sat[16], sbt[16];
    palette(*a, *b, p);
    for (int i = 0; i < 16; ++i) {
        const int index = nearest(t[i], p, &d);
        const float frac = index == 0 ? 0.0f : (index == 1 ? 1.0f : (float)(index - 1) / 7.0f);
        const float alpha = 1.0f - frac, beta = frac;
        saa[i] = w[i] * alpha * alpha;
        sab[i] = w[i] * alpha * beta;
        sbb[i] = w[i] * beta * beta;
        sat[i] = w[i] * alpha * t[i];
        sbt[i] = w[i] * beta * t[i];
    }
    const float Saa = sum16(saa), Sab = sum16(sab), Sbb = sum16(sbb), Sat = sum16(sat), Sbt = sum16(sbt);
    const float det = Saa * Sbb - Sab * Sab;
    bool ok = det > 1e-6f * (Saa * Sbb + 1e-30f);
    const float safe = ok ? det : 1.0f;
    const float fa = clamp(rint((Sbb * Sat - Sab * Sbt) / safe), CODE_LOW, CODE_HIGH);
    const float fb = clamp(rint((Saa * Sbt - Sab * Sat) / safe), CODE_LOW, CODE_HIGH);
    ok = ok && fa >= fb;
    if (ok && weighted_error(t, w, fa, fb) < weighted_error(t, w, *a, *b)) {
        *a = fa;
        *b = fb;
    }
}

/* The search of step 2 at radius (RADIUS for BC5, SCALAR_RADIUS for BC4: a constant at each call,
 * so the loops unroll as before). */
static void endpoints(const float *t, const float *w, int radius, float *a_out, float *b_out, float *hi_out, float *lo_out)
{
    float high = t[0], low = t[0];
    for (int i = 1; i < 16; ++i) {
        high = fmax(high, t[i]);
        low = fmin(low, t[i]);
    }
    const float hi = clamp(ceil(high), CODE_LOW, CODE_HIGH);
    const float lo = clamp(floor(low), CODE_LOW, CODE_HIGH);
    *hi_out = hi;
    *lo_out = lo;
    float centre_a = hi, centre_b = lo; /* the centre: (hi, lo) or its refit */
    refit(t, w, &centre_a, &centre_b);
    *a_out = centre_a;
    *b_out = centre_b;
    if (radius == 0)
        return; /* fast: the centre */
    float best = INFINITY, best_a = centre_a, best_b = centre_b;
    for (int i = -radius; i <= radius; ++i)
        for (int j = -radius; j <= radius; ++j) {
            const float a = clamp(centre_a + (float)i, CODE_LOW, CODE_HIGH);
            const float b = clamp(centre_b + (float)j, CODE_LOW, CODE_HIGH);
            const float error = a >= b ? weighted_error(t, w, a, b) : INFINITY;
            if (error < best) {
                best = error;
                best_a = a;
                best_b = b;
            }
        }
    *a_out = best_a;
    *b_out = best_b;
}

/* The three nearest palette entries to v, nearest first, ties to the lower index (NumPy's stable
 * argsort). The joint choice looks only at these per channel: 9 pairs instead of 64. */
static void nearest3(float v, const float *p, int *c)
{
    for (int r = 0; r < 3; ++r) {
        int best = 0;
        float best_d = INFINITY;
        for (int k = 0; k < 8; ++k) {
            if ((r > 0 && k == c[0]) || (r > 1 && k == c[1]))
                continue;
            const float d = (v - p[k]) * (v - p[k]);
            if (d < best_d) {
                best_d = d;
                best = k;
            }
        }
        c[r] = best;
    }
}

/* Each texel's three nearest entries of one channel's palette (nearest3 of the clamped value). */
static void candidates(const float3 *n, bool x, const float *p, int *c)
{
    for (int i = 0; i < 16; ++i)
        nearest3(clamp(x ? n[i].x : n[i].y, -1.0f, 1.0f), p, c + 3 * i);
}

/* Per texel the (x index, y index) pair among the candidates (cx, cy: candidates()) minimizing
 * d^2; returns Σ d^2. */
static float joint_choice(const float3 *n, const float *px, const float *py, const int *cx, const int *cy, int *ix, int *iy)
{
    float e[16];
    for (int i = 0; i < 16; ++i) {
        float best = INFINITY;
        int bx = cx[3 * i], by = cy[3 * i];
        for (int a = 0; a < 3; ++a)
            for (int b = 0; b < 3; ++b) {
                const float d = distance2(n[i], px[cx[3 * i + a]], py[cy[3 * i + b]]);
                if (d < best) {
                    best = d;
                    bx = cx[3 * i + a];
                    by = cy[3 * i + b];
                }
            }
        ix[i] = bx;
        iy[i] = by;
        e[i] = best;
    }
    return sum16(e);
}

/* Per texel the (x index, y index) pair among each channel's three nearest entries minimizing
 * d^2; returns Σ d^2. */
static float joint_indices(const float3 *n, const float *px, const float *py, int *ix, int *iy)
{
    int cx[48], cy[48];
    candidates(n, true, px, cx);
    candidates(n, false, py, cy);
    return joint_choice(n, px, py, cx, cy, ix, iy);
}

#ifdef POLISH
/* Σ_i min over the moving channel's entries of d^2, the other channel's values fixed per texel. */
static float channel_cost(const float3 *n, float a, float b, const float *other, bool moving_is_x)
{
    float p[8], e[16];
    decoded_palette(a, b, p);
    for (int i = 0; i < 16; ++i) {
        float best = INFINITY;
        for (int k = 0; k < 8; ++k) {
            const float d = moving_is_x ? distance2(n[i], p[k], other[i]) : distance2(n[i], other[i], p[k]);
            best = fmin(best, d);
        }
        e[i] = best;
    }
    return sum16(e);
}

/* One step of a channel's endpoints: of the moves a - 1, b - 1, b + 1, a + 1 (clamped to the codes,
 * a >= b kept), the one whose channel_cost is lowest and below the current pair's. Against the full
 * descent it replaced (eight moves, repeated until none helps, two rounds, after a +-4 search) it
 * keeps about 60% of the gain over normal at half the time (docs/blocks.md, "The best decision"). */
static void polish(const float3 *n, float *a, float *b, const float *other, bool moving_is_x)
{
    const float moves[4][2] = {{-1.0f, 0.0f}, {0.0f, -1.0f}, {0.0f, 1.0f}, {1.0f, 0.0f}};
    float best = channel_cost(n, *a, *b, other, moving_is_x), best_a = *a, best_b = *b;
    for (int m = 0; m < 4; ++m) {
        const float na = clamp(*a + moves[m][0], CODE_LOW, CODE_HIGH);
        const float nb = clamp(*b + moves[m][1], CODE_LOW, CODE_HIGH);
        const float cost = channel_cost(n, na, nb, other, moving_is_x);
        if (na >= nb && cost < best) {
            best = cost;
            best_a = na;
            best_b = nb;
        }
    }
    *a = best_a;
    *b = best_b;
}
#endif

static void store_bc4(__global uchar *out, float a, float b, const int *index)
{
#ifdef SIGNED
    out[0] = as_uchar((char)(int)a);
    out[1] = as_uchar((char)(int)b);
#else
    out[0] = (uchar)(int)a;
    out[1] = (uchar)(int)b;
#endif
    ulong bits = 0;
    for (int i = 0; i < 16; ++i)
        bits |= (ulong)index[i] << (3 * i);
    for (int k = 0; k < 6; ++k)
        out[2 + k] = (uchar)(bits >> (8 * k));
}

__kernel void encode_bc5(__global const float *normals, int height, int width, __global uchar *blocks)
{
    const int bx = get_global_id(0), by = get_global_id(1);
    const int blocks_wide = get_global_size(0);
    float3 n[16];
    float t[2][16], w[2][16], v[2][16];
    for (int i = 0; i < 16; ++i) {
        const int row = min(4 * by + i / 4, height - 1), col = min(4 * bx + i % 4, width - 1);
        n[i] = vload3((size_t)row * width + col, normals);
        float zz = fmax(n[i].z, 0.1f);
        zz = zz * zz;
        v[0][i] = clamp(n[i].x, -1.0f, 1.0f);
        v[1][i] = clamp(n[i].y, -1.0f, 1.0f);
        for (int c = 0; c < 2; ++c) {
            t[c][i] = v[c][i] * CODE_SCALE + CODE_OFFSET;
            w[c][i] = 1.0f + v[c][i] * v[c][i] / zz;
        }
    }
    float ax, bx_, ay, by_, hx, lx, hy, ly;
    endpoints(t[0], w[0], RADIUS, &ax, &bx_, &hx, &lx);
    endpoints(t[1], w[1], RADIUS, &ay, &by_, &hy, &ly);
#ifdef SECOND_REFIT
    /* fast: the centre refitted once more (for its own nearest indices), which moves the
     * endpoints of a block whose first refit changed them; the indices are chosen jointly below. */
    refit(t[0], w[0], &ax, &bx_);
    refit(t[1], w[1], &ay, &by_);
#endif
    float px[8], py[8];
    int ix[16], iy[16];
#ifdef JOINT
    /* Finalists: each channel's searched pair or its range pair (hi, lo), by the joint d^2. A
     * channel's palettes and candidates are made once per option; an option equal to the first is
     * not tried again (its cost would tie, and ties go to the first); the winner's indices are
     * the finalist loop's own. */
    {
        const float xa[2] = {ax, hx}, xb[2] = {bx_, lx}, ya[2] = {ay, hy}, yb[2] = {by_, ly};
        const int nx = (hx == ax && lx == bx_) ? 1 : 2, ny = (hy == ay && ly == by_) ? 1 : 2;
        float pxs[2][8], pys[2][8];
        int cxs[2][48], cys[2][48];
        for (int s = 0; s < nx; ++s) {
            decoded_palette(xa[s], xb[s], pxs[s]);
            candidates(n, true, pxs[s], cxs[s]);
        }
        for (int s = 0; s < ny; ++s) {
            decoded_palette(ya[s], yb[s], pys[s]);
            candidates(n, false, pys[s], cys[s]);
        }
        float best = INFINITY;
        int wx = 0, wy = 0;
        for (int f = 0; f < 4; ++f) {
            const int sx = f & 1, sy = f >> 1;
            if (sx >= nx || sy >= ny)
                continue;
            int jx[16], jy[16];
            const float cost = joint_choice(n, pxs[sx], pys[sy], cxs[sx], cys[sy], jx, jy);
            if (cost < best) {
                best = cost;
                wx = sx;
                wy = sy;
                for (int i = 0; i < 16; ++i) {
                    ix[i] = jx[i];
                    iy[i] = jy[i];
                }
            }
        }
        ax = xa[wx];
        bx_ = xb[wx];
        ay = ya[wy];
        by_ = yb[wy];
        for (int k = 0; k < 8; ++k) {
            px[k] = pxs[wx][k];
            py[k] = pys[wy][k];
        }
    }
#ifdef POLISH
    float other[16];
    for (int i = 0; i < 16; ++i)
        other[i] = py[iy[i]];
    polish(n, &ax, &bx_, other, true);
    decoded_palette(ax, bx_, px);
    joint_indices(n, px, py, ix, iy);
    for (int i = 0; i < 16; ++i)
        other[i] = px[ix[i]];
    polish(n, &ay, &by_, other, false);
    decoded_palette(ay, by_, py);
    joint_indices(n, px, py, ix, iy);
#endif
#else
    /* fast: the centre pair, each texel's indices chosen jointly (never farther than the
     * per-channel nearest pair, which is among the nine). */
    decoded_palette(ax, bx_, px);
    decoded_palette(ay, by_, py);
    joint_indices(n, px, py, ix, iy);
#endif
    __global uchar *out = blocks + ((size_t)by * blocks_wide + bx) * 16;
    store_bc4(out, ax, bx_, ix);
    store_bc4(out + 8, ay, by_, iy);
}

__kernel void encode_bc4(__global const float *values, int height, int width, __global uchar *blocks)
{
    const int bx = get_global_id(0), by = get_global_id(1);
    const int blocks_wide = get_global_size(0);
    float t[16], w[16];
    for (int i = 0; i < 16; ++i) {
        const int row = min(4 * by + i / 4, height - 1), col = min(4 * bx + i % 4, width - 1);
        t[i] = clamp(values[(size_t)row * width + col], SCALAR_LOW, 1.0f) * SCALAR_SCALE;
        w[i] = 1.0f;
    }
    float a, b, hi, lo, p[8], d;
    endpoints(t, w, SCALAR_RADIUS, &a, &b, &hi, &lo);
    palette(a, b, p);
    int index[16];
    for (int i = 0; i < 16; ++i)
        index[i] = nearest(t[i], p, &d);
    store_bc4(blocks + ((size_t)by * blocks_wide + bx) * 8, a, b, index);
}
