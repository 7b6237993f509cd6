/* cubemap.cl — normalization cube maps (Cg Tutorial, chapter 8): build one, and sample one the way
 * a GPU samples a cube map.
 *
 * Math and conventions (docs/conventions.md, "Normalization cube map"):
 *   Faces +X, -X, +Y, -Y, +Z, -Z (0..5). A cube is a (6, N, N, 3) buffer: face, row, column,
 *   channel, row 0 first. Texel (column i, row j) has sc = 2(i + 0.5)/N - 1, tc = 2(j + 0.5)/N - 1
 *   and direction FACE_AXES[f] * (sc, tc, 1):
 *     +X (1, -tc, -sc)  -X (-1, -tc, sc)  +Y (sc, 1, tc)  -Y (sc, -1, -tc)
 *     +Z (sc, -tc, 1)   -Z (-sc, -tc, -1)
 *   Each matrix is a signed permutation, so its transpose is its inverse and gives the cube map
 *   selection table of the GL/D3D specifications: (sc, tc, ma) = FACE_AXES[f]^T * r.
 *   Face selection: major axis = largest |component|; ties go to the earlier axis in x, y, z order;
 *   the sign of that component picks + or -. s = (sc/|ma| + 1)/2, t = (tc/|ma| + 1)/2.
 *   A texel stores normalize(direction) range compressed (rgb = n/2 + 1/2), or signed for snorm8,
 *   normalized in the face's frame: (sc, tc, 1) / sqrt(sc*sc + tc*tc + 1), then turned to the face.
 *
 * Build options:
 *   STORAGE  = STORAGE_UNORM8 | STORAGE_CG | STORAGE_SNORM8 | STORAGE_UNORM16 | STORAGE_HALF
 *              | STORAGE_FLOAT  (the texel storage; for lookups it only selects the decoding)
 *   FILTER   = FILTER_NEAREST | FILTER_BILINEAR          (lookups)
 *   SEAMLESS = 0 | 1                                      (bilinear lookups)
 *   CHANNELS = 3 | 4   texel stride of the cube read by lookups (a fourth channel is ignored)
 *   SPAN     = 16 | 0  whether the program holds the 16-lane unorm8 build and its floor (their
 *                      float16 math is one 512-bit vector on AVX-512, which some device
 *                      compilers cannot lower: the host leaves them out there, and for every
 *                      program that does not launch them)
 *
 * Bit-identity with the NumPy reference (normaltools/reference/cubemap.py): every float32
 * operation is written in the reference's order, sqrt and '/' are the IEEE operations on this
 * device, and contraction into fma is switched off below — an fma in sc*sc + tc*tc + 1 changes the
 * length by an ulp, which moves a unorm8 rounding now and then and would break the bit-for-bit test.
 */
#pragma OPENCL FP_CONTRACT OFF

#include "common.h"

#define STORAGE_UNORM8 1
#define STORAGE_CG 2
#define STORAGE_SNORM8 3
#define STORAGE_UNORM16 4
#define STORAGE_HALF 5
#define STORAGE_FLOAT 6

#define FILTER_NEAREST 1
#define FILTER_BILINEAR 2

#ifndef STORAGE
#error "define STORAGE (normaltools/cubemap.py names it for each storage)"
#endif
#ifndef FILTER
#define FILTER FILTER_BILINEAR
#endif
#ifndef SEAMLESS
#define SEAMLESS 1
#endif
#ifndef CHANNELS
#define CHANNELS 3
#endif
#ifndef SPAN
#define SPAN 0
#endif
#if SPAN != 0 && SPAN != 16
#error "SPAN must be 16 or 0"
#endif

#if STORAGE == STORAGE_UNORM8 || STORAGE == STORAGE_CG
typedef uchar texel_t;
typedef uchar3 texel3_t;
#elif STORAGE == STORAGE_SNORM8
typedef char texel_t;
typedef char3 texel3_t;
#elif STORAGE == STORAGE_UNORM16
typedef ushort texel_t;
typedef ushort3 texel3_t;
#elif STORAGE == STORAGE_HALF
typedef half texel_t; /* storage only: read and written with vload_half/vstore_half */
#elif STORAGE == STORAGE_FLOAT
typedef float texel_t;
typedef float3 texel3_t;
#else
#error "unknown STORAGE"
#endif

/* The face table, written once: face f maps (sc, tc, 1) to its direction; rows x, y, z. */
__constant float FACE_AXES[6][3][3] = {
    {{0, 0, 1}, {0, -1, 0}, {-1, 0, 0}},  /* +X */
    {{0, 0, -1}, {0, -1, 0}, {1, 0, 0}},  /* -X */
    {{1, 0, 0}, {0, 0, 1}, {0, 1, 0}},    /* +Y */
    {{1, 0, 0}, {0, 0, -1}, {0, -1, 0}},  /* -Y */
    {{1, 0, 0}, {0, -1, 0}, {0, 0, 1}},   /* +Z */
    {{-1, 0, 0}, {0, -1, 0}, {0, 0, -1}}, /* -Z */
};

/* Texel centre 2(index + 0.5)/N - 1 in (-1, 1); one past the edge (index -1 or N) it lies just
 * outside. Evaluated as (2 index + 1 - N) / N: the integer numerator is exact, so there is one
 * rounding and coordinate(N - 1 - i) = -coordinate(i) exactly (the unorm8 build needs that). */
inline float texel_coordinate(int index, int size)
{
    return (float)(2 * index + 1 - size) / (float)size;
}

/* FACE_AXES[face] * (sc, tc, w); with w = 1 the direction through (sc, tc). The products with
 * 0 and +-1 are exact, so each component is a signed copy of sc, tc or w. */
inline float3 face_vector(int face, float sc, float tc, float w)
{
    return (float3)(FACE_AXES[face][0][0] * sc + FACE_AXES[face][0][1] * tc + FACE_AXES[face][0][2] * w,
                    FACE_AXES[face][1][0] * sc + FACE_AXES[face][1][1] * tc + FACE_AXES[face][1][2] * w,
                    FACE_AXES[face][2][0] * sc + FACE_AXES[face][2][1] * tc + FACE_AXES[face][2][2] * w);
}

inline float3 face_direction(int face, float sc, float tc)
{
    return face_vector(face, sc, tc, 1.0f);
}

/* (sc, tc) / |ma| of direction r on face f, given magnitude = |ma| > 0: (sc, tc, ma) =
 * FACE_AXES[f]^T * r (column 0 of the face matrix gives sc, column 1 tc, column 2 ma). */
inline void face_coordinates(int f, float3 r, float magnitude, float *sc, float *tc)
{
    const float sc_major = FACE_AXES[f][0][0] * r.x + FACE_AXES[f][1][0] * r.y + FACE_AXES[f][2][0] * r.z;
    const float tc_major = FACE_AXES[f][0][1] * r.x + FACE_AXES[f][1][1] * r.y + FACE_AXES[f][2][1] * r.z;
    *sc = sc_major / magnitude;
    *tc = tc_major / magnitude;
}

/* Face selection with the tie rule x before y before z. Writes the face and (sc, tc) / |ma| in
 * [-1, 1]; returns 0 for a direction with no direction (non-finite, or largest |component| below
 * FLT_MIN, so that flushing denormals to zero cannot make the kernel and reference disagree). */
inline int select_face(float3 r, int *face, float *sc, float *tc)
{
    const float ax = fabs(r.x), ay = fabs(r.y), az = fabs(r.z);
    int axis;
    float major;
    if (ax >= ay && ax >= az) {
        axis = 0;
        major = r.x;
    } else if (ay >= az) {
        axis = 1;
        major = r.y;
    } else {
        axis = 2;
        major = r.z;
    }
    if (!(isfinite(r.x) && isfinite(r.y) && isfinite(r.z)) || fabs(major) < FLT_MIN)
        return 0;
    *face = 2 * axis + (major < 0.0f ? 1 : 0);
    face_coordinates(*face, r, fabs(major), sc, tc);
    return 1;
}

/* ---- texel storage ------------------------------------------------------------------------- */

/* Round to nearest even of |v| < 2^22 with the 1.5 * 2^23 trick (see unorm8_lanes below):
 * UNORM*_FROM_UNIT's rule, several times faster than PoCL's convert_*_sat_rte. */
#define ROUND_LOW_BITS(v, mask) (as_uint3((v) + (float3)(12582912.0f)) & (mask))

inline void store_texel(__global texel_t *cube, size_t texel, float3 unit)
{
    const float3 compressed = RANGE_COMPRESS(unit); /* in [0, 1]: no saturation needed */
#if STORAGE == STORAGE_UNORM8
    vstore3(convert_uchar3(ROUND_LOW_BITS(compressed * 255.0f, 0xffu)), texel, cube);
#elif STORAGE == STORAGE_CG
    /* The Cg Tutorial's original: unsigned char = 128 + 127 v, truncated toward zero (C's
     * float-to-integer conversion). 0 stores 128, +1 stores 255, -1 stores 1 (decodes to
     * -253/255). Decoded as unorm8 it is (254/255) v plus +-1/255 of rounding noise: vectors
     * come back 0.4% short, not tilted. */
    vstore3(convert_uchar3_sat(128.0f + 127.0f * unit), texel, cube);
#elif STORAGE == STORAGE_SNORM8
    /* |127 v| <= 127: the trick works for negative values too, leaving round(127 v) in two's
     * complement in the low byte. */
    vstore3(as_char3(convert_uchar3(ROUND_LOW_BITS(unit * 127.0f, 0xffu))), texel, cube);
#elif STORAGE == STORAGE_UNORM16
    vstore3(convert_ushort3(ROUND_LOW_BITS(compressed * 65535.0f, 0xffffu)), texel, cube);
#elif STORAGE == STORAGE_HALF
    vstore_half3_rte(compressed, texel, cube);
#else
    vstore3(compressed, texel, cube);
#endif
}

/* Texel (channel stride CHANNELS) back to a vector, as the reference's decode_texels does. */
inline float3 load_texel(__global const texel_t *cube, size_t texel)
{
#if CHANNELS == 3
    const size_t base = texel * 3;
#else
    const size_t base = texel * CHANNELS;
#endif
#if STORAGE == STORAGE_UNORM8 || STORAGE == STORAGE_CG
    const float3 q = convert_float3((uchar3)(cube[base], cube[base + 1], cube[base + 2]));
    return RANGE_EXPAND(q / 255.0f);
#elif STORAGE == STORAGE_SNORM8
    const float3 q = convert_float3((char3)(cube[base], cube[base + 1], cube[base + 2]));
    return fmax(q / 127.0f, -1.0f);
#elif STORAGE == STORAGE_UNORM16
    const float3 q = convert_float3((ushort3)(cube[base], cube[base + 1], cube[base + 2]));
    return RANGE_EXPAND(q / 65535.0f);
#elif STORAGE == STORAGE_HALF
    return RANGE_EXPAND((float3)(vload_half(base, cube), vload_half(base + 1, cube), vload_half(base + 2, cube)));
#else
    return RANGE_EXPAND((float3)(cube[base], cube[base + 1], cube[base + 2]));
#endif
}

inline size_t texel_index(int face, int row, int column, int size)
{
    return ((size_t)face * size + row) * size + column;
}

/* ---- build ------------------------------------------------------------------------------- */

/* One work item per texel position, all six faces: global size (N, N) = (column, row). Every
 * face's texel (i, j) is a signed permutation of the same (sc, tc, 1) / length, so the square
 * root and the three divisions are done once (the face matrices only copy and negate, which is
 * exact). sqrt and '/' rather than rsqrt: rsqrt is not correctly rounded, and the reference must
 * reproduce every bit. */
__kernel void build_cubemap(__global texel_t *cube, const int size)
{
    const int column = get_global_id(0);
    const int row = get_global_id(1);
    const float sc = texel_coordinate(column, size);
    const float tc = texel_coordinate(row, size);
    const float length = sqrt(sc * sc + tc * tc + 1.0f);
    const float a = sc / length, b = tc / length, c = 1.0f / length;
    for (int face = 0; face < 6; ++face)
        store_texel(cube, texel_index(face, row, column, size), face_vector(face, a, b, c));
}

#if SPAN == 16
/* The default storage's fast path, for N a multiple of 16 (other sizes use build_cubemap):
 * one work item builds 16 texels of row j and the same 16 of row N - 1 - j, on all six faces;
 * global size (N/16, N/2). Same bits as the reference. Where a per-texel kernel spends its time
 * on PoCL (measured, 1024^2 faces): in sqrt and the divisions, in convert_uchar_sat_rte and in
 * scattering 3-byte texels, each several times a store. So:
 * - Six faces share one (a, b, c) = (sc, tc, 1) / length per position (as in build_cubemap),
 *   quantized once each for +-a, +-b, +-c (negation is exact).
 * - Row N - 1 - j has tc negated exactly (texel_coordinate is antisymmetric), hence the same
 *   length, a and c and b negated: its texels are the same six quantized vectors with +b and -b
 *   swapped. That halves the square roots, divisions and roundings.
 * - Rounding uses the 1.5 * 2^23 trick: adding it leaves round-to-nearest-even(v) in the low
 *   mantissa bits, exact for 0 <= v < 2^22; here v is in [0, 255] since |a|, |b|, |c| <= 1.
 *   It is UNORM8_FROM_UNIT's rounding rule, without PoCL's slow saturating conversion.
 * - Packing: each texel becomes one 24-bit word x | y << 8 | z << 16, lane by lane; the 48 bytes
 *   of 16 texels are then 12 words, word 3g + k (group g of 4 texels, k = 0, 1, 2) being
 *   t[4g + k] >> 8k | t[4g + k + 1] << (24 - 8k): two lane gathers, two per-lane shifts and an
 *   or, stored as three uint4 (48 bytes per span, 4-byte aligned). Measured ~25% faster
 *   than assembling each word from the x, y and z bytes with twelve gathers. */
inline uint16 unorm8_lanes(float16 v)
{
    return as_uint16(RANGE_COMPRESS(v) * 255.0f + (float16)(12582912.0f)) & 0xffu;
}

/* Component `axis` of face `face` is FACE_AXES[face][axis] . (a, b, c): one of +-a, +-b, +-c.
 * The face loop below is unrolled, so these tests on the constant table fold away. */
inline uint16 face_component(int face, int axis, uint16 pa, uint16 na, uint16 pb, uint16 nb,
                             uint16 pc, uint16 nc)
{
    const float m0 = FACE_AXES[face][axis][0], m1 = FACE_AXES[face][axis][1];
    const float m2 = FACE_AXES[face][axis][2];
    return m0 > 0 ? pa : m0 < 0 ? na : m1 > 0 ? pb : m1 < 0 ? nb : m2 > 0 ? pc : nc;
}

/* 16 texels (x, y, z bytes in the low 8 bits of each lane) to 48 bytes at texel `first`. */
inline void store_span16(__global uchar *cube, size_t first, uint16 x, uint16 y, uint16 z)
{
    const uint16 t = x | (y << 8) | (z << 16);
    const uint16 low = (uint16)(t.s0, t.s1, t.s2, t.s4, t.s5, t.s6, t.s8, t.s9,
                                t.sa, t.sc, t.sd, t.se, 0, 0, 0, 0)
                       >> (uint16)(0, 8, 16, 0, 8, 16, 0, 8, 16, 0, 8, 16, 0, 0, 0, 0);
    const uint16 high = (uint16)(t.s1, t.s2, t.s3, t.s5, t.s6, t.s7, t.s9, t.sa,
                                 t.sb, t.sd, t.se, t.sf, 0, 0, 0, 0)
                        << (uint16)(24, 16, 8, 24, 16, 8, 24, 16, 8, 24, 16, 8, 0, 0, 0, 0);
    const uint16 words = low | high;
    __global uint *out = (__global uint *)(cube + first * 3);
    vstore4(words.s0123, 0, out);
    vstore4(words.s4567, 1, out);
    vstore4(words.s89ab, 2, out);
}

__kernel void build_cubemap_unorm8_span16(__global uchar *cube, const int size)
{
    const int column0 = get_global_id(0) * 16;
    const int row = get_global_id(1); /* < N/2; row N - 1 - row is built too */
    const int mirror = size - 1 - row;
    if (row >= mirror) /* a global size past (N/16, N/2) must not write twice or out of bounds */
        return;
    /* texel_coordinate of the 16 columns: exact even integers over N */
    const float16 numerators = (float16)(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30)
                               + (float)(2 * column0 + 1 - size);
    const float16 sc = numerators / (float)size;
    const float16 tc = (float16)(texel_coordinate(row, size));
    const float16 length = sqrt(sc * sc + tc * tc + 1.0f);
    const float16 a = sc / length, b = tc / length, c = 1.0f / length;
    const uint16 pa = unorm8_lanes(a), na = unorm8_lanes(-a), pb = unorm8_lanes(b);
    const uint16 nb = unorm8_lanes(-b), pc = unorm8_lanes(c), nc = unorm8_lanes(-c);
#pragma unroll
    for (int face = 0; face < 6; ++face) {
        store_span16(cube, texel_index(face, row, column0, size),
                     face_component(face, 0, pa, na, pb, nb, pc, nc),
                     face_component(face, 1, pa, na, pb, nb, pc, nc),
                     face_component(face, 2, pa, na, pb, nb, pc, nc));
        store_span16(cube, texel_index(face, mirror, column0, size), /* +b and -b swapped */
                     face_component(face, 0, pa, na, nb, pb, pc, nc),
                     face_component(face, 1, pa, na, nb, pb, pc, nc),
                     face_component(face, 2, pa, na, nb, pb, pc, nc));
    }
}

#endif /* SPAN == 16 */

/* ---- lookups ----------------------------------------------------------------------------- */

/* Texel (column, row) of face where exactly one index is one past the edge (-1 or N): the
 * adjacent texel of the neighbouring face, without a table of edge adjacencies and orientations
 * (the reference's neighbour_texel, step for step). The neighbouring face is the one the border
 * texel's centre, continued on the face's plane, lands in (major component 1 + 1/N against at
 * most 1 - 1/N: no tie). The texel there is the one holding the point where the face edge
 * crosses the border texel's row or column: that point lies on both faces, with |ma| = 1 and
 * coordinates that are exact copies of -1, 1 and the texel centre, half a texel from any texel
 * boundary, so rounding cannot move it at any N. (Projecting the border texel's centre itself
 * lands only 1/(N + 1) of a texel from a boundary near the corners, which float32 misses above
 * N ~ 4096.) Near corners the neighbour's texel is not where the extrapolated grid puts it (the
 * faces meet at 90 degrees), which makes the seamless error there first order in 1/N, as on
 * GPUs. */
inline float3 across_one_edge(__global const texel_t *cube, int face, int column, int row, int size)
{
    const float sc = texel_coordinate(column, size), tc = texel_coordinate(row, size);
    int other;
    float other_sc, other_tc;
    select_face(face_direction(face, sc, tc), &other, &other_sc, &other_tc); /* |major| > 1 */
    face_coordinates(other, face_direction(face, clamp(sc, -1.0f, 1.0f), clamp(tc, -1.0f, 1.0f)),
                     1.0f, &other_sc, &other_tc); /* on the edge, |ma| = 1 exactly */
    const int other_column = clamp((int)floor((other_sc + 1.0f) * 0.5f * (float)size), 0, size - 1);
    const int other_row = clamp((int)floor((other_tc + 1.0f) * 0.5f * (float)size), 0, size - 1);
    return load_texel(cube, texel_index(other, other_row, other_column, size));
}

/* Texel (column, row) of face, or past an edge (seamless) the neighbouring face's texel; past a
 * corner the average of the corner texel and its two neighbours across the edges, summed in the
 * reference's order (inside + past column + past row). across_one_edge has one call site, in a
 * loop: inlined at two (the edge's and the corner's), Intel's CPU compiler (2026.2) returned wrong
 * vectors for every lookup, inside the faces too (right with -cl-opt-disable). */
inline float3 fetch(__global const texel_t *cube, int face, int column, int row, int size)
{
#if SEAMLESS
    const int column_inside = column >= 0 && column < size;
    const int row_inside = row >= 0 && row < size;
    if (column_inside && row_inside)
        return load_texel(cube, texel_index(face, row, column, size));
    const int clamped_column = clamp(column, 0, size - 1);
    const int clamped_row = clamp(row, 0, size - 1);
    const int corner = !column_inside && !row_inside;
    float3 sum = load_texel(cube, texel_index(face, clamped_row, clamped_column, size));
    for (int k = 0; k < 1 + corner; ++k) { /* k = 0: the column's edge where it is past */
        const int past_column = k == 0 && !column_inside;
        const float3 across = across_one_edge(cube, face, past_column ? column : clamped_column,
                                              past_column ? clamped_row : row, size);
        sum = corner ? sum + across : across;
    }
    return corner ? sum / 3.0f : sum;
#else
    /* GL_CLAMP_TO_EDGE on the face: the edge texel repeats, nothing comes from the neighbour. */
    return load_texel(cube, texel_index(face, clamp(row, 0, size - 1), clamp(column, 0, size - 1), size));
#endif
}

/* One work item per direction: directions and vectors are packed (M, 3) float32. A direction
 * with no direction gives the zero vector. */
__kernel void lookup_cubemap(__global const texel_t *cube, const int size,
                             __global const float *directions, __global float *vectors,
                             const int count)
{
    const int k = get_global_id(0);
    if (k >= count)
        return;
    int face;
    float sc, tc;
    if (!select_face(vload3(k, directions), &face, &sc, &tc)) {
        vstore3((float3)(0.0f), k, vectors);
        return;
    }
    const float u = (sc + 1.0f) * 0.5f * (float)size; /* texel i covers [i, i + 1) */
    const float v = (tc + 1.0f) * 0.5f * (float)size;
#if FILTER == FILTER_NEAREST
    const int column = clamp((int)floor(u), 0, size - 1);
    const int row = clamp((int)floor(v), 0, size - 1);
    vstore3(load_texel(cube, texel_index(face, row, column, size)), k, vectors);
#else
    const float x = u - 0.5f; /* texel centres at integer x, y */
    const float y = v - 0.5f;
    const float column0 = floor(x);
    const float row0 = floor(y);
    const float fx = x - column0;
    const float fy = y - row0;
    const int c = (int)column0;
    const int r = (int)row0;
    const float3 result = ((1.0f - fx) * (1.0f - fy)) * fetch(cube, face, c, r, size)
                          + (fx * (1.0f - fy)) * fetch(cube, face, c + 1, r, size)
                          + ((1.0f - fx) * fy) * fetch(cube, face, c, r + 1, size)
                          + (fx * fy) * fetch(cube, face, c + 1, r + 1, size);
    vstore3(result, k, vectors);
#endif
}

/* ---- baselines for benchmarks/bench_cubemap.py ------------------------------------------- */

/* Writes the bytes of a build, one texel per work item, global size (N, N, 6), and computes
 * nothing. */
__kernel void fill_cubemap(__global texel_t *cube, const int size)
{
    const int column = get_global_id(0);
    const int row = get_global_id(1);
    const int face = get_global_id(2);
#if STORAGE == STORAGE_HALF
    vstore_half3((float3)(0.5f), texel_index(face, row, column, size), cube);
#else
    vstore3((texel3_t)((texel_t)face), texel_index(face, row, column, size), cube);
#endif
}

#if SPAN == 16
/* Writes the same bytes as build_cubemap_unorm8_span16 with the same stores (uchar cubes):
 * three uint4 per 16 texels. Global size (N/16, N, 6). */
__kernel void fill_cubemap_span16(__global uchar *cube, const int size)
{
    const int column0 = get_global_id(0) * 16;
    __global uint *out = (__global uint *)(cube + texel_index(get_global_id(2), get_global_id(1),
                                                              column0, size) * 3);
    const uint4 words = (uint4)(get_global_id(2));
    vstore4(words, 0, out);
    vstore4(words, 1, out);
    vstore4(words, 2, out);
}

#endif /* SPAN == 16 */

/* What a cube map lookup replaces: normalize() of each vector. */
__kernel void normalize_vectors(__global const float *directions, __global float *vectors,
                                const int count)
{
    const int k = get_global_id(0);
    if (k >= count)
        return;
    vstore3(normalize(vload3(k, directions)), k, vectors);
}
