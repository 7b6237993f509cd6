/* mikktspace_peer.c — calls the original mikktspace.c's genTangSpaceDefault on flat per-corner
 * arrays (not part of normaltools). Built by normaltools/bench/mikktspace.py as a shared library
 * that leaves genTangSpaceDefault undefined: the symbol comes from the test oracle's extension
 * (tests/oracles.py builds pymikktspace 0.3.0, which compiles mikktspace.c into it), loaded first
 * with RTLD_GLOBAL. Its callbacks read C arrays, not pymikktspace's Python objects, so the time
 * measured is MikkTSpace's own, as benchmarks/mikktspace_driver.c measures it.
 *
 * The two structs are the interface mikktspace.h documents (seven callbacks, then the context
 * holding the interface and the user's pointer), declared here because the header is not kept. */

typedef struct Context Context;
typedef struct {
    int (*faces)(const Context *);
    int (*vertices_of_face)(const Context *, const int);
    void (*position)(const Context *, float [], const int, const int);
    void (*normal)(const Context *, float [], const int, const int);
    void (*texcoord)(const Context *, float [], const int, const int);
    void (*set_basic)(const Context *, const float [], const float, const int, const int);
    void *set_full; /* unused: NULL */
} Interface;
struct Context { Interface *interface; void *user; };

extern int genTangSpaceDefault(const Context *);

typedef struct { int faces; const float *p, *n, *t; float *out; } Data;

static int faces(const Context *c) { return ((Data *)c->user)->faces; }
static int vertices_of_face(const Context *c, const int f) { (void)c; (void)f; return 3; }
static void position(const Context *c, float o[], const int f, const int v)
{ const float *s = ((Data *)c->user)->p + 9 * f + 3 * v; o[0] = s[0]; o[1] = s[1]; o[2] = s[2]; }
static void normal(const Context *c, float o[], const int f, const int v)
{ const float *s = ((Data *)c->user)->n + 9 * f + 3 * v; o[0] = s[0]; o[1] = s[1]; o[2] = s[2]; }
static void texcoord(const Context *c, float o[], const int f, const int v)
{ const float *s = ((Data *)c->user)->t + 6 * f + 2 * v; o[0] = s[0]; o[1] = s[1]; }
static void set_basic(const Context *c, const float t[], const float sign, const int f, const int v)
{ float *d = ((Data *)c->user)->out + 12 * f + 4 * v; d[0] = t[0]; d[1] = t[1]; d[2] = t[2]; d[3] = sign; }

/* Tangents (F·3, 4) of F triangles given per corner: positions (F·3, 3), normals (F·3, 3), uv
 * (F·3, 2). Returns genTangSpaceDefault's result (1: done). */
int mikktspace_corners(int triangle_count, const float *positions, const float *normals, const float *uv,
                       float *tangents)
{
    Data data = {triangle_count, positions, normals, uv, tangents};
    Interface interface = {faces, vertices_of_face, position, normal, texcoord, set_basic, 0};
    Context context = {&interface, &data};
    return genTangSpaceDefault(&context);
}
