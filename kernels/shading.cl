/* shading.cl — tangent-space shading of ray hits (docs/conventions.md, "Shading (tangent space)").
 *
 * interpolate: attributes at a hit, weights (1 - b1 - b2, b1, b2) on the triangle's corners; the
 *   normal and tangent are interpolated and NOT renormalized (MikkTSpace's per-pixel rule), w is
 *   corner 0's.
 * shade: per pixel
 *   n_t  = the normal map at uv, bilinear with repeat wrapping (texel centres at
 *          ((col + 1/2)/W, 1 - (row + 1/2)/H)), renormalized; (0, 0, 1) without a map;
 *   B    = w * cross(vN, vT);  n_world = normalize(n_t.x vT + n_t.y B + n_t.z vN);
 *   world lighting:   l = normalize(L), v = normalize(V), n = n_world;
 *   tangent lighting: L, V rotated by the rows vT, B, vN (the notes' way), n = n_t;
 *   h = normalize(l + v) (or l, h given, the cube map variant);
 *   diffuse = max(n.l, 0); specular = n.h^shininess (power(): whole exponents by squaring)
 *   where n.l > 0 and n.h > 0, else 0 (pow is
 *   never given a negative base: NaN in OpenCL);
 *   colour = ambient albedo + (1 - shadow) light (kd diffuse albedo + ks specular spec_colour).
 *   normalize(0) = 0: a light at the shaded point or l = -v adds nothing, never NaN.
 *   The bilinear blend is a + (b - a) f, so a map of equal texels returns that texel exactly: a
 *   flat float map reproduces the unmapped shading bit for bit.
 *
 *   With MIP_LEVELS > 1 the map is a mip chain sampled trilinearly at a per-pixel lod (below).
 *
 * Build options: NORMAL_MAP, LIGHTING_TANGENT, DIRECTIONAL, GIVEN_LH (each 0 or 1), MIP_LEVELS.
 * params (floats): eye xyz, light xyz (position, or direction towards the light), light colour,
 *   albedo, specular colour, ambient, kd, ks, shininess, background rgb.
 */

#ifndef NORMAL_MAP
#define NORMAL_MAP 0
#endif
#ifndef LIGHTING_TANGENT
#define LIGHTING_TANGENT 0
#endif
#ifndef DIRECTIONAL
#define DIRECTIONAL 0
#endif
#ifndef GIVEN_LH
#define GIVEN_LH 0
#endif
#ifndef MIP_LEVELS
#define MIP_LEVELS 1
#endif

/* wrap_index_long, FLAT_NORMAL */
#include "common.h"

/* The shading's threshold: every vector with a positive squared length keeps its direction, and
 * only a zero one (a light at the shaded point, l = −v, a map average that cancels exactly) has
 * none — the rule of the reference (normaltools/reference/shading.py, safe_normalize). Kept
 * apart from common.h's unit_or, whose threshold (1e-6) and length (sqrt(dot(v, v)), not this
 * sum of squares) would move rendered pixels. */
#define SHADING_MIN_LENGTH_SQUARED 0.0f

static float3 safe_normalize(float3 x)
{
    float length2 = x.x * x.x + x.y * x.y + x.z * x.z;
    return length2 > SHADING_MIN_LENGTH_SQUARED ? x / sqrt(length2) : (float3)(0.0f);
}

__kernel void interpolate(__global const float *positions, __global const float *normals,
                          __global const float *tangents, __global const float *uvs,
                          __global const int *indices, __global const int *triangle,
                          __global const float *barycentric, const int count,
                          __global float *out_position, __global float *out_normal,
                          __global float *out_tangent, __global float *out_uv)
{
    int i = get_global_id(0);
    if (i >= count)
        return;
    int f = triangle[i];
    if (f < 0) {
        vstore3((float3)(0.0f), i, out_position);
        vstore3((float3)(0.0f), i, out_normal);
        vstore4((float4)(0.0f), i, out_tangent);
        vstore2((float2)(0.0f), i, out_uv);
        return;
    }
    int3 c = vload3(f, indices);
    float2 b = vload2(i, barycentric);
    float b0 = 1.0f - b.x - b.y;
    vstore3(b0 * vload3(c.x, positions) + b.x * vload3(c.y, positions) + b.y * vload3(c.z, positions),
            i, out_position);
    vstore3(b0 * vload3(c.x, normals) + b.x * vload3(c.y, normals) + b.y * vload3(c.z, normals),
            i, out_normal);
    float4 t0 = vload4(c.x, tangents), t1 = vload4(c.y, tangents), t2 = vload4(c.z, tangents);
    float3 t = b0 * t0.xyz + b.x * t1.xyz + b.y * t2.xyz;
    vstore4((float4)(t, t0.w), i, out_tangent);
    vstore2(b0 * vload2(c.x, uvs) + b.x * vload2(c.y, uvs) + b.y * vload2(c.z, uvs), i, out_uv);
}

#if NORMAL_MAP
/* Bilinear, repeat-wrapped, not renormalized: level (offset, width, height) of the texel buffer. */
static float3 bilinear(__global const float *map, int offset, int width, int height, float2 uv)
{
    float x = uv.x * (float)width - 0.5f;
    float y = (1.0f - uv.y) * (float)height - 0.5f;
    float x0 = floor(x), y0 = floor(y);
    float fx = x - x0, fy = y - y0;
    /* repeat wrapping of possibly large or negative texel indices */
    long c0 = wrap_index_long((long)x0, width), r0 = wrap_index_long((long)y0, height);
    int c1 = (int)((c0 + 1) % width), r1 = (int)((r0 + 1) % height);
    __global const float *level = map + 3 * (long)offset;
    float3 a = vload3(r0 * width + c0, level), b = vload3(r0 * width + c1, level);
    float3 c = vload3(r1 * width + c0, level), d = vload3(r1 * width + c1, level);
    float3 top = a + (b - a) * fx;
    float3 bottom = c + (d - c) * fx;
    return top + (bottom - top) * fy;
}

/* safe_normalize, and the flat normal where that leaves the zero vector: the shading's own
 * unit-or-flat rule (SHADING_MIN_LENGTH_SQUARED), not common.h's unit_or_flat. */
static float3 safe_unit_or_flat(float3 v)
{
    float3 n = safe_normalize(v);
    return (n.x == 0.0f && n.y == 0.0f && n.z == 0.0f) ? FLAT_NORMAL : n;
}

/* Level table: (offset in texels, width, height) per level, level 0 first. MIP_LEVELS > 1 samples
 * trilinearly at lod (clamped to the chain): the unnormalized bilinear samples of levels floor(lod)
 * and floor(lod) + 1 blended, then renormalized; lod <= 0 is exactly level 0's bilinear sample. */
static float3 sample_normal_map(__global const float *map, __constant int *levels, float lod, float2 uv)
{
#if MIP_LEVELS > 1
    lod = clamp(lod, 0.0f, (float)(MIP_LEVELS - 1));
    int k0 = (int)floor(lod);
    int k1 = min(k0 + 1, MIP_LEVELS - 1);
    float f = lod - (float)k0;
    float3 s0 = bilinear(map, levels[3 * k0], levels[3 * k0 + 1], levels[3 * k0 + 2], uv);
    float3 s1 = bilinear(map, levels[3 * k1], levels[3 * k1 + 1], levels[3 * k1 + 2], uv);
    return safe_unit_or_flat(s0 + (s1 - s0) * f);
#else
    return safe_unit_or_flat(bilinear(map, 0, levels[1], levels[2], uv));
#endif
}
#endif

/* x^e for x > 0: by repeated squaring where e is a whole number up to 4096 (the usual Blinn
 * exponents; a few ulp from the correctly rounded power, and ≈ 2× faster a frame on PoCL than
 * pow), else pow. */
static float power(float x, float e)
{
    if (e == floor(e) && e <= 4096.0f) {
        int k = (int)e;
        float result = 1.0f, square = x;
        while (k) {
            if (k & 1)
                result *= square;
            k >>= 1;
            if (k)
                square *= square;
        }
        return result;
    }
    return pow(x, e);
}

__kernel void shade(__global const float *positions, __global const float *normals,
                    __global const float *tangents, __global const float *uvs,
                    __global const uchar *hit, __global const uchar *shadow,
                    __global const float *map, __constant int *levels, __global const float *lods,
                    __constant float *params, __global const float *given_lh, const int count,
                    __global float *out_color, __global float *out_normal)
{
    int i = get_global_id(0);
    if (i >= count)
        return;
    if (!hit[i]) {
        vstore3((float3)(params[19], params[20], params[21]), i, out_color);
        vstore3((float3)(0.0f), i, out_normal);
        return;
    }
    float3 p = vload3(i, positions);
    float3 vn = vload3(i, normals);
    float4 tw = vload4(i, tangents);
    float3 vt = tw.xyz;
    float3 b = tw.w * cross(vn, vt);
#if NORMAL_MAP
    float3 nt = sample_normal_map(map, levels, MIP_LEVELS > 1 ? lods[i] : 0.0f, vload2(i, uvs));
#else
    float3 nt = FLAT_NORMAL;
#endif
    float3 n_world = safe_normalize(nt.x * vt + nt.y * b + nt.z * vn);
    float3 eye = (float3)(params[0], params[1], params[2]);
    float3 light = (float3)(params[3], params[4], params[5]);
#if DIRECTIONAL
    float3 big_l = light;
#else
    float3 big_l = light - p;
#endif
    float3 big_v = eye - p;
#if LIGHTING_TANGENT
    big_l = (float3)(dot(big_l, vt), dot(big_l, b), dot(big_l, vn));
    big_v = (float3)(dot(big_v, vt), dot(big_v, b), dot(big_v, vn));
    float3 n = nt;
#else
    float3 n = n_world;
#endif
#if GIVEN_LH
    float3 l = vload3(2 * i, given_lh), h = vload3(2 * i + 1, given_lh);
#else
    float3 l = safe_normalize(big_l);
    float3 h = safe_normalize(l + safe_normalize(big_v));
#endif
    float n_dot_l = dot(n, l), n_dot_h = dot(n, h);
    float diffuse = fmax(n_dot_l, 0.0f);
    float specular = (n_dot_l > 0.0f && n_dot_h > 0.0f) ? power(n_dot_h, params[18]) : 0.0f;
    float lit = shadow[i] ? 0.0f : 1.0f;
    float3 albedo = (float3)(params[9], params[10], params[11]);
    float3 colour = params[15] * albedo
        + lit * (float3)(params[6], params[7], params[8])
              * (params[16] * diffuse * albedo
                 + params[17] * specular * (float3)(params[12], params[13], params[14]));
    vstore3(colour, i, out_color);
    vstore3(n_world, i, out_normal);
}
