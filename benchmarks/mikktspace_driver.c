/* mikktspace_driver.c — times the original mikktspace.c (not part of normaltools; compiled by
 * benchmarks/bench_bake.py against the mikktspace.c/.h of the pymikktspace sdist, downloaded at
 * benchmark time). Input file: int32 F, then per corner float32 positions (F·3·3), normals
 * (F·3·3), uv (F·3·2). Output file: float32 tangents (F·3·4). Prints the best of R runs, seconds.
 * Callbacks read flat per-corner arrays: the cost measured is MikkTSpace's, not the caller's. */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "mikktspace.h"

typedef struct { int faces; const float *p, *n, *t; float *out; } Data;

static int faces(const SMikkTSpaceContext *c) { return ((Data *)c->m_pUserData)->faces; }
static int verts(const SMikkTSpaceContext *c, const int f) { (void)c; (void)f; return 3; }
static void pos(const SMikkTSpaceContext *c, float o[], const int f, const int v)
{ const float *s = ((Data *)c->m_pUserData)->p + 9 * f + 3 * v; o[0] = s[0]; o[1] = s[1]; o[2] = s[2]; }
static void nrm(const SMikkTSpaceContext *c, float o[], const int f, const int v)
{ const float *s = ((Data *)c->m_pUserData)->n + 9 * f + 3 * v; o[0] = s[0]; o[1] = s[1]; o[2] = s[2]; }
static void tex(const SMikkTSpaceContext *c, float o[], const int f, const int v)
{ const float *s = ((Data *)c->m_pUserData)->t + 6 * f + 2 * v; o[0] = s[0]; o[1] = s[1]; }
static void set(const SMikkTSpaceContext *c, const float t[], const float sign, const int f, const int v)
{ float *d = ((Data *)c->m_pUserData)->out + 12 * f + 4 * v; d[0] = t[0]; d[1] = t[1]; d[2] = t[2]; d[3] = sign; }

int main(int argc, char **argv)
{
    if (argc != 4) { fprintf(stderr, "usage: %s IN OUT RUNS\n", argv[0]); return 2; }
    FILE *in = fopen(argv[1], "rb");
    int f = 0;
    if (!in || fread(&f, 4, 1, in) != 1) return 1;
    float *p = malloc(36 * (size_t)f), *n = malloc(36 * (size_t)f), *t = malloc(24 * (size_t)f);
    float *out = malloc(48 * (size_t)f);
    if (fread(p, 36, f, in) != (size_t)f || fread(n, 36, f, in) != (size_t)f || fread(t, 24, f, in) != (size_t)f) return 1;
    fclose(in);
    Data data = {f, p, n, t, out};
    SMikkTSpaceInterface api = {faces, verts, pos, nrm, tex, set, NULL};
    SMikkTSpaceContext context = {&api, &data};
    double best = 1e30;
    for (int r = 0; r < atoi(argv[3]); r++) {
        struct timespec a, b;
        clock_gettime(CLOCK_MONOTONIC, &a);
        if (!genTangSpaceDefault(&context)) return 1;
        clock_gettime(CLOCK_MONOTONIC, &b);
        double s = (b.tv_sec - a.tv_sec) + 1e-9 * (b.tv_nsec - a.tv_nsec);
        if (s < best) best = s;
    }
    FILE *o = fopen(argv[2], "wb");
    fwrite(out, 48, f, o);
    fclose(o);
    printf("%.6f\n", best);
    return 0;
}
