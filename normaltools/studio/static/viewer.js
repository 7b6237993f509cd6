// The studio's lit 3D view: WebGL 2, the project's own code (no library).
//
// The exact frame is what `normaltools render` draws, by docs/render.md's rules ("Camera",
// "Shading"); docs/studio.md, "The 3D view", says how and what was measured:
// - the rasterizer only decides which triangle each pixel sees; the attributes come from the
//   pixel-centre ray of raycast/camera.py (vertical fov, pixel centres, row 0 at the top)
//   intersected with that triangle, walking to the neighbour where the ray misses it;
// - the per-pixel frame from the *unnormalized* interpolated vN and vT, B = w·cross(vN, vT), w
//   from the triangle's first corner;
// - the map bilinear with repeat wrapping at render's texel centres, texel by texel, trilinear
//   over mips.normal_mip_chain's levels at λ = log2 of the texel footprint measured between
//   neighbouring pixels as render.mip_lod measures it (a first pass writes each pixel's uv);
// - world lighting, Lambert + Blinn (pow of positive bases only), sRGB (IEC 61966-2-1) encoded in
//   the shader, the scene's background (black).
// While the view moves, interactive frames (the rasterizer's interpolation, the texture unit's
// trilinear filter, the canvas's drawing buffer shrunk to half its size, which the browser scales
// up as it composites the page) stand in; the exact frame follows 150 ms after the last change.
//
//   const viewer = new Viewer(canvas);
//   await viewer.load({ scene: "torus", tangents: "mikktspace", normalMapId: "brick" });
//   viewer.setConvention("both");          // OpenGL left, DirectX (green flipped) right
//   const fps = await viewer.measureFps(60);                 // interactive frames
//   const exactFps = await viewer.measureFps(5, { exact: true });
//
// Drag orbits the camera about its target, the wheel zooms, shift-drag moves the light.

const TOKEN = new URLSearchParams(location.search).get("token");

async function request(path, options = {}) {
  const headers = { "X-Studio-Token": TOKEN, ...(options.headers || {}) };
  const response = await fetch(path, { ...options, headers });
  if (!response.ok) {
    let message = `${response.status} ${response.statusText}`;
    try {
      message = (await response.json()).error;
    } catch (_) {
      // not JSON: keep the status line
    }
    throw new Error(message);
  }
  return response.arrayBuffer();
}

/** A pack (scene_api.py): uint32 n, n bytes of JSON, then the arrays at 4 + n + offset. */
export function unpack(buffer) {
  const length = new DataView(buffer).getUint32(0, true);
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, 4, length)));
  const arrays = {};
  for (const [name, entry] of Object.entries(header.arrays)) {
    const count = entry.shape.reduce((a, b) => a * b, 1);
    const Type = entry.dtype === "uint32" ? Uint32Array : Float32Array;
    arrays[name] = { data: new Type(buffer, 4 + length + entry.offset, count), shape: entry.shape };
  }
  return { header, arrays };
}

// Both vertex shaders' camera: world to view (right, true up, −forward) and the projection.
const CAMERA = `uniform vec3 uEye;
uniform vec3 uRight;
uniform vec3 uTrueUp;
uniform vec3 uForward;
uniform vec4 uProjection;  // f/aspect, f, A, B: clip = (f/a·x, f·y, A·z + B, −z)
vec4 clipPosition(vec3 position) {
  vec3 relative = position - uEye;
  vec3 view = vec3(dot(relative, uRight), dot(relative, uTrueUp), -dot(relative, uForward));
  return vec4(uProjection.x * view.x, uProjection.y * view.y, uProjection.z * view.z + uProjection.w, -view.z);
}
`;

// What both surfaces give the shading: the point, its interpolated frame and its uv.
const HIT = `struct Hit {
  vec3 position;
  vec3 normal;
  vec4 tangent;
  vec2 uv;
};
`;

const VERTEX = `#version 300 es
precision highp float;
layout(location = 0) in vec3 aPosition;  // the triangle's corners, one vertex each (not indexed)
layout(location = 1) in uint aTriangle;
${CAMERA}flat out uint vTriangle;
invariant gl_Position;
void main() {
  gl_Position = clipPosition(aPosition);
  vTriangle = aTriangle;
}`;

// The rasterizer only says which triangle a pixel sees (and so hides the others); the
// attributes come from the pixel-centre ray of raycast/camera.py intersected with that triangle,
// as render interpolates them at its ray hits (a rasterizer's snapped vertices and its own
// interpolation would put uv off by a few hundredths of a pixel, which a minified brick map
// shows as 3–7/255).
const SURFACE = `
precision highp float;
precision highp int;
precision highp sampler2D;
precision highp usampler2D;
flat in uint vTriangle;
uniform usampler2D uIndices;     // (a, b, c, 0) per triangle, texel i at (i % 2048, i / 2048)
uniform usampler2D uNeighbours;  // the triangles across the edges opposite a, b, c (2^32 − 1: none)
uniform sampler2D uPositions;    // (x, y, z, u) per vertex
uniform sampler2D uNormals;      // (x, y, z, v) per vertex
uniform sampler2D uTangents;     // (x, y, z, w) per vertex
uniform ivec4 uViewport;         // x, y, width, height of this picture in the canvas
uniform vec3 uEye;
uniform vec3 uRight;
uniform vec3 uTrueUp;
uniform vec3 uForward;
uniform float uTanHalfFov;
uniform vec2 uTiling;

ivec2 slot(uint i) {
  return ivec2(int(i % 2048u), int(i / 2048u));
}

${HIT}
// raycast/camera.py: pixel (col, row) looks along forward + k·(2x/W − 1)·(W/H)·right +
// k·(1 − 2y/H)·true_up through its centre, row 0 at the top.
Hit surfaceHit() {
  float width = float(uViewport.z);
  float height = float(uViewport.w);
  float x = gl_FragCoord.x - float(uViewport.x);
  float y = height - (gl_FragCoord.y - float(uViewport.y));
  float sx = uTanHalfFov * (2.0 * x / width - 1.0) * (width / height);
  float sy = uTanHalfFov * (1.0 - 2.0 * y / height);
  vec3 d = uForward + sx * uRight + sy * uTrueUp;
  // The ray's barycentrics on the rasterized triangle; where they fall outside it (a pixel
  // centre within the rasterizer's sub-pixel snapping of an edge, or, at grazing angles, of a
  // few squashed triangles), walk across the edge of the most negative one to the neighbour,
  // up to 8 triangles, as point location by walking does: the triangle render's ray hits.
  uint triangle = vTriangle;
  uvec4 corner;
  vec4 p0;
  vec4 p1;
  vec4 p2;
  float b0;
  float b1;
  float b2;
  for (int step = 0; step < 8; step++) {
    corner = texelFetch(uIndices, slot(triangle), 0);
    p0 = texelFetch(uPositions, slot(corner.x), 0);
    p1 = texelFetch(uPositions, slot(corner.y), 0);
    p2 = texelFetch(uPositions, slot(corner.z), 0);
    // Möller–Trumbore relative to the eye: (1 − b1 − b2, b1, b2) on corners (a, b, c)
    vec3 e1 = p1.xyz - p0.xyz;
    vec3 e2 = p2.xyz - p0.xyz;
    vec3 pv = cross(d, e2);
    float det = dot(e1, pv);
    vec3 tv = uEye - p0.xyz;
    b1 = dot(tv, pv) / det;
    vec3 qv = cross(tv, e1);
    b2 = dot(d, qv) / det;
    b0 = 1.0 - b1 - b2;
    float least = min(b0, min(b1, b2));
    if (least >= 0.0) break;
    uvec4 neighbours = texelFetch(uNeighbours, slot(triangle), 0);
    uint next = least == b0 ? neighbours.x : (least == b1 ? neighbours.y : neighbours.z);
    if (next == 0xFFFFFFFFu || step == 7) break;
    triangle = next;
  }
  if (min(b0, min(b1, b2)) < 0.0) {
    // no neighbour to go on to (a border, a seam's split vertices): the nearby point on the edge
    b0 = max(b0, 0.0);
    b1 = max(b1, 0.0);
    b2 = max(b2, 0.0);
    float sum = b0 + b1 + b2;
    b0 /= sum;
    b1 /= sum;
    b2 /= sum;
  }
  vec4 n0 = texelFetch(uNormals, slot(corner.x), 0);
  vec4 n1 = texelFetch(uNormals, slot(corner.y), 0);
  vec4 n2 = texelFetch(uNormals, slot(corner.z), 0);
  vec4 t0 = texelFetch(uTangents, slot(corner.x), 0);
  vec4 t1 = texelFetch(uTangents, slot(corner.y), 0);
  vec4 t2 = texelFetch(uTangents, slot(corner.z), 0);
  Hit hit;
  hit.position = b0 * p0.xyz + b1 * p1.xyz + b2 * p2.xyz;
  hit.normal = b0 * n0.xyz + b1 * n1.xyz + b2 * n2.xyz;
  // the sign w is the triangle's first corner's
  hit.tangent = vec4(b0 * t0.xyz + b1 * t1.xyz + b2 * t2.xyz, t0.w);
  hit.uv = (b0 * vec2(p0.w, n0.w) + b1 * vec2(p1.w, n1.w) + b2 * vec2(p2.w, n2.w)) * uTiling;
  return hit;
}
`;

// The interactive frames (while dragging; measureFps's default): the rasterizer's own
// interpolation, the texture unit's trilinear filtering at its own λ and half the resolution
// (Viewer._shrink; docs/studio.md, "The 3D view"); the exact frame follows when the interaction stops.
const FAST_VERTEX = `#version 300 es
precision highp float;
layout(location = 0) in vec3 aPosition;
layout(location = 1) in vec3 aNormal;
layout(location = 2) in vec4 aTangent;
layout(location = 3) in vec2 aUv;
${CAMERA}out vec3 vPosition;
out vec3 vNormal;
out vec3 vTangent;
flat out float vSign;  // the provoking (last) vertex's: the triangle's first corner (indices turned)
out vec2 vUv;
void main() {
  gl_Position = clipPosition(aPosition);
  vPosition = aPosition;
  vNormal = aNormal;
  vTangent = aTangent.xyz;
  vSign = aTangent.w;
  vUv = aUv;
}`;

const FAST_SURFACE = `
precision highp float;
precision highp int;
precision highp sampler2D;
in vec3 vPosition;
in vec3 vNormal;
in vec3 vTangent;
flat in float vSign;
in vec2 vUv;
uniform vec3 uEye;
uniform vec2 uTiling;
uniform sampler2D uMapLinear;  // the same levels, trilinear and repeating in the texture unit
${HIT}Hit surfaceHit() {
  Hit hit;
  hit.position = vPosition;
  hit.normal = vNormal;
  hit.tangent = vec4(vTangent, vSign);
  hit.uv = vUv * uTiling;
  return hit;
}
`;

// Pass 1: each pixel's uv (tiled) and a hit flag, for the footprint between neighbours.
const UV_FRAGMENT = `#version 300 es
${SURFACE}
out vec4 outUv;
void main() {
  outUv = vec4(surfaceHit().uv, 1.0, 0.0);
}`;

const shadeFragment = (fast) => `#version 300 es
${fast ? "#define FAST 1\n" + FAST_SURFACE : SURFACE}
uniform sampler2D uMap;      // RGB32F, level k = normal_mip_chain's level k, fetched texel by texel
uniform int uLevels;         // 0: no map
#ifndef FAST
uniform sampler2D uUvPass;   // pass 1's uv and hit flag (RGBA32F), same pixels as this pass
#endif
uniform int uLodMode;        // 0: neighbours (render.mip_lod), 1: dFdx/dFdy (no float colour buffer)
uniform float uGreen;        // +1 OpenGL, −1 DirectX (the map's green flipped before use)
uniform vec3 uLight;
uniform bool uDirectional;
uniform vec3 uLightColor;
uniform vec3 uAlbedo;
uniform vec3 uSpecularColor;
uniform float uAmbient;
uniform float uDiffuse;
uniform float uSpecular;
uniform float uShininess;
out vec4 outColor;

vec3 safeNormalize(vec3 x) {
  float length2 = dot(x, x);
  return length2 > 0.0 ? x / sqrt(length2) : vec3(0.0);
}

vec3 unitOrFlat(vec3 n) {
  n = safeNormalize(n);
  return (n.x == 0.0 && n.y == 0.0 && n.z == 0.0) ? vec3(0.0, 0.0, 1.0) : n;
}

int wrapIndex(float i, int n) {
  float fn = float(n);
  float m = i - fn * floor(i / fn);
  if (m < 0.0) m += fn;
  if (m >= fn) m -= fn;
  return int(m);
}

// reference.shading.bilinear: texel (row, col) at uv ((col + ½)/W, 1 − (row + ½)/H), repeat,
// blended as a + (b − a)·f.
vec3 bilinear(int level, vec2 uv) {
  ivec2 size = textureSize(uMap, level);
  float x = uv.x * float(size.x) - 0.5;
  float y = (1.0 - uv.y) * float(size.y) - 0.5;
  float x0 = floor(x);
  float y0 = floor(y);
  float fx = x - x0;
  float fy = y - y0;
  int c0 = wrapIndex(x0, size.x);
  int r0 = wrapIndex(y0, size.y);
  int c1 = c0 + 1 == size.x ? 0 : c0 + 1;
  int r1 = r0 + 1 == size.y ? 0 : r0 + 1;
  vec3 a = texelFetch(uMap, ivec2(c0, r0), level).xyz;
  vec3 b = texelFetch(uMap, ivec2(c1, r0), level).xyz;
  vec3 c = texelFetch(uMap, ivec2(c0, r1), level).xyz;
  vec3 d = texelFetch(uMap, ivec2(c1, r1), level).xyz;
  vec3 top = a + (b - a) * fx;
  vec3 bottom = c + (d - c) * fx;
  return top + (bottom - top) * fy;
}

#ifndef FAST
// render.mip_lod: per axis the smaller squared step (forward, backward) to a neighbour that hit,
// 0 with none; the longer axis; ½·log2 of it.
float neighbourStep(ivec2 p, ivec2 d, vec2 texels, vec2 scale) {
  float best = -1.0;
  for (int side = 0; side < 2; side++) {
    ivec2 q = side == 0 ? p + d : p - d;
    if (q.x < uViewport.x || q.y < uViewport.y || q.x >= uViewport.x + uViewport.z || q.y >= uViewport.y + uViewport.w) continue;
    vec4 other = texelFetch(uUvPass, q, 0);
    if (other.z < 0.5) continue;
    vec2 difference = other.xy * scale - texels;
    float length2 = dot(difference, difference);
    best = best < 0.0 ? length2 : min(best, length2);
  }
  return max(best, 0.0);
}

float mapLod(vec2 uv) {
  vec2 scale = vec2(textureSize(uMap, 0));
  float footprint2;
  if (uLodMode == 0) {
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec2 texels = texelFetch(uUvPass, p, 0).xy * scale;
    footprint2 = max(neighbourStep(p, ivec2(1, 0), texels, scale), neighbourStep(p, ivec2(0, 1), texels, scale));
  } else {
    vec2 du = dFdx(uv);
    vec2 dv = dFdy(uv);
    du = (du - round(du)) * scale;  // a seam's whole-tile jump is no footprint (the map repeats)
    dv = (dv - round(dv)) * scale;
    footprint2 = max(dot(du, du), dot(dv, dv));
  }
  return clamp(0.5 * log2(max(footprint2, 1e-30)), -64.0, 64.0);
}

#endif

vec3 sampleMap(vec2 uv) {
  if (uLevels == 0) return vec3(0.0, 0.0, 1.0);
#ifdef FAST
  return unitOrFlat(texture(uMapLinear, vec2(uv.x, 1.0 - uv.y)).xyz);
#else
  float lod = clamp(mapLod(uv), 0.0, float(uLevels - 1));
  float k0 = floor(lod);
  int level0 = int(k0);
  int level1 = min(level0 + 1, uLevels - 1);
  float f = lod - k0;
  vec3 s0 = bilinear(level0, uv);
  vec3 s1 = bilinear(level1, uv);
  return unitOrFlat(s0 + (s1 - s0) * f);
#endif
}

vec3 encodeSrgb(vec3 linear) {
  vec3 x = clamp(linear, 0.0, 1.0);
  vec3 curve = 1.055 * pow(max(x, vec3(1e-30)), vec3(1.0 / 2.4)) - 0.055;
  return mix(curve, 12.92 * x, lessThanEqual(x, vec3(0.0031308)));
}

void main() {
  Hit hit = surfaceHit();
  vec3 vn = hit.normal;
  vec3 vt = hit.tangent.xyz;
  vec3 b = hit.tangent.w * cross(vn, vt);
  vec3 nt = sampleMap(hit.uv);
  nt.y *= uGreen;
  vec3 n = safeNormalize(nt.x * vt + nt.y * b + nt.z * vn);
  vec3 bigL = uDirectional ? uLight : uLight - hit.position;
  vec3 bigV = uEye - hit.position;
  vec3 l = safeNormalize(bigL);
  vec3 h = safeNormalize(l + safeNormalize(bigV));
  float nDotL = dot(n, l);
  float nDotH = dot(n, h);
  float diffuse = max(nDotL, 0.0);
  float specular = (nDotL > 0.0 && nDotH > 0.0) ? pow(nDotH, uShininess) : 0.0;
  vec3 color = uAmbient * uAlbedo
    + uLightColor * (uDiffuse * diffuse * uAlbedo + uSpecular * specular * uSpecularColor);
  outColor = vec4(encodeSrgb(color), 1.0);
}`;

function compile(gl, source, type) {
  const shader = gl.createShader(type);
  gl.shaderSource(shader, source);
  gl.compileShader(shader);
  if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS)) {
    throw new Error(`viewer: shader does not compile: ${gl.getShaderInfoLog(shader)}`);
  }
  return shader;
}

function program(gl, vertex, fragment) {
  const linked = gl.createProgram();
  gl.attachShader(linked, compile(gl, vertex, gl.VERTEX_SHADER));
  gl.attachShader(linked, compile(gl, fragment, gl.FRAGMENT_SHADER));
  gl.linkProgram(linked);
  if (!gl.getProgramParameter(linked, gl.LINK_STATUS)) {
    throw new Error(`viewer: program does not link: ${gl.getProgramInfoLog(linked)}`);
  }
  const uniforms = {};
  const count = gl.getProgramParameter(linked, gl.ACTIVE_UNIFORMS);
  for (let i = 0; i < count; i++) {
    const name = gl.getActiveUniform(linked, i).name;
    uniforms[name] = gl.getUniformLocation(linked, name);
  }
  return { program: linked, uniforms };
}

const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
const scale3 = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
const dot3 = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const cross3 = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const norm3 = (a) => Math.sqrt(dot3(a, a));
const unit3 = (a) => scale3(a, 1 / norm3(a));

/** Rotate v about the unit axis k by angle (Rodrigues). */
function rotate(v, k, angle) {
  const c = Math.cos(angle);
  const s = Math.sin(angle);
  return add(add(scale3(v, c), scale3(cross3(k, v), s)), scale3(k, dot3(k, v) * (1 - c)));
}

export class Viewer {
  /** @param {HTMLCanvasElement} canvas */
  constructor(canvas, { interactive = true, preserveDrawingBuffer = true } = {}) {
    this.canvas = canvas;
    const gl = canvas.getContext("webgl2", {
      antialias: false,
      alpha: false,
      depth: true,
      premultipliedAlpha: false,
      preserveDrawingBuffer,
    });
    if (!gl) throw new Error("viewer: this browser has no WebGL 2");
    this.gl = gl;
    this.floatTargets = !!gl.getExtension("EXT_color_buffer_float");
    this.shadeProgram = program(gl, VERTEX, shadeFragment(false));
    this.fastProgram = program(gl, FAST_VERTEX, shadeFragment(true));
    this.linearFloat = !!gl.getExtension("OES_texture_float_linear");
    this.linearSampler = gl.createSampler();
    const filter = this.linearFloat ? gl.LINEAR : gl.NEAREST;
    gl.samplerParameteri(this.linearSampler, gl.TEXTURE_MIN_FILTER, this.linearFloat ? gl.LINEAR_MIPMAP_LINEAR : gl.NEAREST_MIPMAP_NEAREST);
    gl.samplerParameteri(this.linearSampler, gl.TEXTURE_MAG_FILTER, filter);
    gl.samplerParameteri(this.linearSampler, gl.TEXTURE_WRAP_S, gl.REPEAT);
    gl.samplerParameteri(this.linearSampler, gl.TEXTURE_WRAP_T, gl.REPEAT);
    /** The interactive frames' resolution, a fraction of the canvas's. */
    this.interactiveScale = 0.5;
    this._settle = null;
    this.uvProgram = program(gl, VERTEX, UV_FRAGMENT);
    this.convention = "opengl";
    this.tiling = [1, 1];
    this.textureFilter = "trilinear";
    this.scene = null;
    /** Cull back faces in the interactive frames of closed meshes seen from outside (the scene
     * pack's ``closed``); false draws them all (the tests compare the two). */
    this.cullClosed = true;
    this.levels = 0;
    this.mapTexture = gl.createTexture();
    this.pass = null;
    this.vao = null;
    if (interactive) this._listen();
  }

  /** Fetch a scene and a normal map from the studio and draw them. */
  async load({ scene = "wall", tangents = "analytic", normalMapId = "brick", uvScale = null } = {}) {
    const ticket = (this._loads = (this._loads || 0) + 1);
    const { width, height } = this.fullSize();
    const body = { scene, tangents, width, height };
    if (uvScale) body.uv_scale = uvScale;
    const [sceneBuffer, mapBuffer] = await Promise.all([
      request("/api/scene", {
        method: "POST",
        headers: { "Content-Type": "application/json" },
        body: JSON.stringify(body),
      }),
      normalMapId === null ? null : request(`/api/normalmap?id=${encodeURIComponent(normalMapId)}`),
    ]);
    if (ticket !== this._loads) return this.scene ? this.scene.header : null; // a later load won
    this.setScene(sceneBuffer);
    this.setNormalMap(mapBuffer);
    this.draw();
    return this.scene.header;
  }

  /** A scene pack from POST /api/scene: the mesh, and the camera, light and material to start from. */
  setScene(buffer) {
    const gl = this.gl;
    const { header, arrays } = unpack(buffer);
    if (this.vao) {
      gl.deleteVertexArray(this.vao);
      gl.deleteVertexArray(this.fastVao);
      for (const b of this.buffers) gl.deleteBuffer(b);
    }
    for (const texture of this.sceneTextures || []) gl.deleteTexture(texture);
    const vertexCount = arrays.positions.shape[0];
    const indices = arrays.indices.data;
    const triangles = indices.length / 3;
    const positions = arrays.positions.data;
    // the vertices as data textures, one texel each: (x, y, z, u), (nx, ny, nz, v), (tx, ty, tz, w)
    const packed = (first, second, secondStride, secondOffset) => {
      const out = new Float32Array(Math.ceil(vertexCount / 2048) * 2048 * 4);
      for (let i = 0; i < vertexCount; i++) {
        out[4 * i] = first[3 * i];
        out[4 * i + 1] = first[3 * i + 1];
        out[4 * i + 2] = first[3 * i + 2];
        out[4 * i + 3] = second[secondStride * i + secondOffset];
      }
      return out;
    };
    const uv = arrays.uv.data;
    const cornerTexels = new Uint32Array(Math.ceil(triangles / 2048) * 2048 * 4);
    for (let t = 0; t < triangles; t++) cornerTexels.set(indices.subarray(3 * t, 3 * t + 3), 4 * t);
    // each triangle's neighbours across the edges opposite its corners, the vertices welded by
    // position to 2^-20 of the mesh's size (so that the walk crosses uv seams and poles, whose
    // split vertices share a place up to rounding: a uv sphere's pole is at sin(π) ≈ 1e-16 off)
    const welded = new Uint32Array(vertexCount);
    const places = new Map();
    const quantum = Math.max(header.bounds.radius, 1e-30) * 2 ** -20;
    const snap = (value) => Math.round(value / quantum);
    for (let i = 0; i < vertexCount; i++) {
      const place = `${snap(positions[3 * i])},${snap(positions[3 * i + 1])},${snap(positions[3 * i + 2])}`;
      const first = places.get(place);
      if (first === undefined) places.set(place, i);
      welded[i] = first === undefined ? i : first;
    }
    const neighbours = new Uint32Array(cornerTexels.length).fill(0xffffffff);
    const open = new Map();
    for (let t = 0; t < triangles; t++) {
      for (let k = 0; k < 3; k++) {
        const a = welded[indices[3 * t + ((k + 1) % 3)]];
        const b = welded[indices[3 * t + ((k + 2) % 3)]];
        const key = a < b ? a * vertexCount + b : b * vertexCount + a;
        const other = open.get(key);
        if (other === undefined) {
          open.set(key, 4 * t + k);
        } else {
          neighbours[4 * t + k] = Math.floor(other / 4);
          neighbours[other] = t;
          open.delete(key);
        }
      }
    }
    this.sceneTextures = [
      this._dataTexture(gl.RGBA32UI, gl.RGBA_INTEGER, gl.UNSIGNED_INT, cornerTexels),
      this._dataTexture(gl.RGBA32F, gl.RGBA, gl.FLOAT, packed(positions, uv, 2, 0)),
      this._dataTexture(gl.RGBA32F, gl.RGBA, gl.FLOAT, packed(arrays.normals.data, uv, 2, 1)),
      this._dataTexture(gl.RGBA32F, gl.RGBA, gl.FLOAT, arrays.tangents.data, vertexCount),
      this._dataTexture(gl.RGBA32UI, gl.RGBA_INTEGER, gl.UNSIGNED_INT, neighbours),
    ];
    // the rasterizer's input: each triangle's corners and its number
    const corners = new Float32Array(triangles * 9);
    const numbers = new Uint32Array(triangles * 3);
    for (let t = 0; t < triangles; t++) {
      for (let k = 0; k < 3; k++) {
        const v = indices[3 * t + k];
        corners[9 * t + 3 * k] = positions[3 * v];
        corners[9 * t + 3 * k + 1] = positions[3 * v + 1];
        corners[9 * t + 3 * k + 2] = positions[3 * v + 2];
        numbers[3 * t + k] = t;
      }
    }
    this.vao = gl.createVertexArray();
    gl.bindVertexArray(this.vao);
    const cornerBuffer = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, cornerBuffer);
    gl.bufferData(gl.ARRAY_BUFFER, corners, gl.STATIC_DRAW);
    gl.enableVertexAttribArray(0);
    gl.vertexAttribPointer(0, 3, gl.FLOAT, false, 0, 0);
    const numberBuffer = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, numberBuffer);
    gl.bufferData(gl.ARRAY_BUFFER, numbers, gl.STATIC_DRAW);
    gl.enableVertexAttribArray(1);
    gl.vertexAttribIPointer(1, 1, gl.UNSIGNED_INT, 0, 0);
    gl.bindVertexArray(null);
    this.buffers = [cornerBuffer, numberBuffer];
    this.vertexCount = triangles * 3;
    // the interactive frames' mesh: indexed vertex attributes; WebGL takes a flat varying from a
    // triangle's last vertex and render takes w from the first corner: (a, b, c) → (b, c, a)
    // keeps the winding and makes a the last
    this.fastVao = gl.createVertexArray();
    gl.bindVertexArray(this.fastVao);
    [
      ["positions", 3],
      ["normals", 3],
      ["tangents", 4],
      ["uv", 2],
    ].forEach(([name, size], location) => {
      const buffer = gl.createBuffer();
      gl.bindBuffer(gl.ARRAY_BUFFER, buffer);
      gl.bufferData(gl.ARRAY_BUFFER, arrays[name].data, gl.STATIC_DRAW);
      gl.enableVertexAttribArray(location);
      gl.vertexAttribPointer(location, size, gl.FLOAT, false, 0, 0);
      this.buffers.push(buffer);
    });
    const turned = new Uint32Array(indices.length);
    for (let i = 0; i < indices.length; i += 3) {
      turned[i] = indices[i + 1];
      turned[i + 1] = indices[i + 2];
      turned[i + 2] = indices[i];
    }
    const elements = gl.createBuffer();
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, elements);
    gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, turned, gl.STATIC_DRAW);
    this.buffers.push(elements);
    gl.bindVertexArray(null);
    const camera = header.camera;
    this.camera = { eye: camera.eye.slice(), target: camera.target.slice(), up: camera.up.slice(), fov: camera.fov };
    this.light = { ...header.light, position: header.light.position.slice() };
    this.material = header.material;
    this.background = header.background;
    this.bounds = header.bounds;
    this.scene = { header };
  }

  _dataTexture(internal, format, type, data, count = null) {
    const gl = this.gl;
    const texels = count === null ? data.length / 4 : count;
    const rows = Math.max(1, Math.ceil(texels / 2048));
    let full = data;
    if (full.length < rows * 2048 * 4) {
      full = new data.constructor(rows * 2048 * 4);
      full.set(data.subarray(0, texels * 4));
    }
    const texture = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, texture);
    gl.texStorage2D(gl.TEXTURE_2D, 1, internal, 2048, rows);
    gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, 0, 2048, rows, format, type, full);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
    gl.bindTexture(gl.TEXTURE_2D, null);
    return texture;
  }

  /** A normal map pack from GET /api/normalmap (its mip chain), or null for none. */
  setNormalMap(buffer) {
    const gl = this.gl;
    if (buffer === null) {
      this.levels = 0;
      return;
    }
    const { header, arrays } = unpack(buffer);
    gl.deleteTexture(this.mapTexture);
    this.mapTexture = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, this.mapTexture);
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 4);
    const levels = header.levels;
    gl.texStorage2D(gl.TEXTURE_2D, levels, gl.RGB32F, header.width, header.height);
    for (let k = 0; k < levels; k++) {
      const { data, shape } = arrays[`level${k}`];
      gl.texSubImage2D(gl.TEXTURE_2D, k, 0, 0, shape[1], shape[0], gl.RGB, gl.FLOAT, data);
    }
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST_MIPMAP_NEAREST);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAX_LEVEL, levels - 1);
    gl.bindTexture(gl.TEXTURE_2D, null);
    this.levels = levels;
    this.map = header;
  }

  /** "opengl", "directx" (the map's green flipped before use) or "both" side by side. */
  setConvention(convention) {
    if (!["opengl", "directx", "both"].includes(convention)) {
      throw new Error(`viewer: the convention is opengl, directx or both, not ${convention}`);
    }
    this.convention = convention;
    this.redraw();
  }

  /** "trilinear" (render's default) or "bilinear" (level 0 only: render's texture_filter="bilinear"). */
  setTextureFilter(filter) {
    if (!["trilinear", "bilinear"].includes(filter)) {
      throw new Error(`viewer: the texture filter is trilinear or bilinear, not ${filter}`);
    }
    this.textureFilter = filter;
    this.redraw();
  }

  /** The map repeated a × b more times (the uv scaled in the shader). */
  setTiling(a, b = a) {
    this.tiling = [Number(a), Number(b)];
    this.redraw();
  }

  setCamera(camera) {
    this.camera = { ...this.camera, ...camera };
    this.redraw();
  }

  /** Any of ambient, diffuse, specular, shininess, albedo, specular_color (render's Material). */
  setMaterial(material) {
    this.material = { ...this.material, ...material };
    this.redraw();
  }

  setLight(light) {
    this.light = { ...this.light, ...light };
    this.redraw();
  }

  _pictures(width, height) {
    if (this.convention !== "both") {
      return [{ x: 0, width, green: this.convention === "directx" ? -1 : 1 }];
    }
    const half = Math.floor(width / 2);
    return [
      { x: 0, width: half, green: 1 },
      { x: half, width: half, green: -1 },
    ];
  }

  _ensurePass() {
    const gl = this.gl;
    const width = this.canvas.width;
    const height = this.canvas.height;
    if (!this.floatTargets) return null;
    if (this.pass && this.pass.width === width && this.pass.height === height) return this.pass;
    if (this.pass) {
      gl.deleteFramebuffer(this.pass.framebuffer);
      gl.deleteTexture(this.pass.texture);
      gl.deleteRenderbuffer(this.pass.depth);
    }
    const texture = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, texture);
    gl.texStorage2D(gl.TEXTURE_2D, 1, gl.RGBA32F, width, height);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
    gl.bindTexture(gl.TEXTURE_2D, null);
    const depth = gl.createRenderbuffer();
    gl.bindRenderbuffer(gl.RENDERBUFFER, depth);
    gl.renderbufferStorage(gl.RENDERBUFFER, gl.DEPTH_COMPONENT24, width, height);
    const framebuffer = gl.createFramebuffer();
    gl.bindFramebuffer(gl.FRAMEBUFFER, framebuffer);
    gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, texture, 0);
    gl.framebufferRenderbuffer(gl.FRAMEBUFFER, gl.DEPTH_ATTACHMENT, gl.RENDERBUFFER, depth);
    const complete = gl.checkFramebufferStatus(gl.FRAMEBUFFER) === gl.FRAMEBUFFER_COMPLETE;
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    if (!complete) {
      this.floatTargets = false;
      return null;
    }
    this.pass = { width, height, texture, depth, framebuffer };
    return this.pass;
  }

  /** The camera basis and projection for a picture of width × height (raycast/camera.py). */
  _view(width, height) {
    const { eye, target, up, fov } = this.camera;
    const forward = unit3(sub(target, eye));
    const right = unit3(cross3(forward, up));
    const trueUp = cross3(right, forward);
    const k = Math.tan((fov * Math.PI) / 360);
    const f = 1 / k;
    const aspect = width / height;
    const centre = this.bounds.centre;
    const radius = Math.max(this.bounds.radius, 1e-30);
    const depth = dot3(sub(centre, eye), forward);
    const far = Math.max(depth + 1.01 * radius, 1e-20);
    const near = Math.max(depth - 1.01 * radius, far * 1e-5);
    const projection = [f / aspect, f, (far + near) / (near - far), (2 * far * near) / (near - far)];
    return { eye, forward, right, trueUp, projection, k };
  }

  _uniforms(p, view, picture, height) {
    const gl = this.gl;
    const u = p.uniforms;
    gl.uniform4i(u.uViewport, picture.x, 0, picture.width, height);
    gl.uniform1f(u.uTanHalfFov, view.k);
    gl.uniform3fv(u.uEye, view.eye);
    gl.uniform3fv(u.uRight, view.right);
    gl.uniform3fv(u.uTrueUp, view.trueUp);
    gl.uniform3fv(u.uForward, view.forward);
    gl.uniform4fv(u.uProjection, view.projection);
    gl.uniform2fv(u.uTiling, this.tiling);
  }

  /** Draw the exact frame now (the two passes at the canvas's resolution), or with ``fast`` an
   *  interactive one (one pass into the canvas shrunk to ``interactiveScale``, ``_shrink``). */
  draw({ fast = false } = {}) {
    const gl = this.gl;
    if (!this.scene) return;
    this._shrink(fast);
    const width = this.canvas.width;
    const height = this.canvas.height;
    gl.bindVertexArray(this.vao);
    gl.enable(gl.DEPTH_TEST);
    gl.depthFunc(gl.LESS);
    gl.disable(gl.CULL_FACE);
    gl.disable(gl.BLEND);
    // A closed, outward-wound mesh seen from outside its bounding sphere: no back face is ever
    // the nearest surface, so culling them changes no pixel (tested for both kinds of frame) and
    // halves the torus's fragments.
    const cull = this.cullClosed && this.scene.header.closed && this._eyeOutsideBounds();
    gl.cullFace(gl.BACK);
    this.sceneTextures.forEach((texture, i) => {
      gl.activeTexture(gl.TEXTURE2 + i);
      gl.bindTexture(gl.TEXTURE_2D, texture);
    });
    const bindScene = (p) => {
      gl.uniform1i(p.uniforms.uIndices, 2);
      gl.uniform1i(p.uniforms.uPositions, 3);
      gl.uniform1i(p.uniforms.uNormals, 4);
      gl.uniform1i(p.uniforms.uTangents, 5);
      gl.uniform1i(p.uniforms.uNeighbours, 6);
    };
    if (fast) {
      gl.bindVertexArray(this.fastVao);
      if (cull) gl.enable(gl.CULL_FACE);
      this._shade(this.fastProgram, width, height, bindScene, "fast");
      gl.disable(gl.CULL_FACE);
    } else {
      const pass = this._ensurePass();
      if (pass) {
        gl.bindFramebuffer(gl.FRAMEBUFFER, pass.framebuffer);
        gl.viewport(0, 0, width, height);
        gl.clearBufferfv(gl.COLOR, 0, [0, 0, 0, 0]);
        gl.clear(gl.DEPTH_BUFFER_BIT);
        gl.useProgram(this.uvProgram.program);
        bindScene(this.uvProgram);
        if (cull) gl.enable(gl.CULL_FACE);
        for (const picture of this._pictures(width, height)) {
          gl.viewport(picture.x, 0, picture.width, height);
          this._uniforms(this.uvProgram, this._view(picture.width, height), picture, height);
          gl.drawArrays(gl.TRIANGLES, 0, this.vertexCount);
        }
        gl.bindFramebuffer(gl.FRAMEBUFFER, null);
      }
      if (cull) gl.enable(gl.CULL_FACE);
      this._shade(this.shadeProgram, width, height, bindScene, pass);
      gl.disable(gl.CULL_FACE);
    }
    for (let unit = 1; unit < 8; unit++) {
      gl.activeTexture(gl.TEXTURE0 + unit);
      gl.bindTexture(gl.TEXTURE_2D, null);
      gl.bindSampler(unit, null);
    }
    gl.activeTexture(gl.TEXTURE0);
    gl.bindVertexArray(null);
  }

  _shade(p, width, height, bindScene, pass) {
    const gl = this.gl;
    const u = p.uniforms;
    gl.viewport(0, 0, width, height);
    gl.clearColor(...this._encode(this.background), 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.useProgram(p.program);
    bindScene(p);
    gl.activeTexture(gl.TEXTURE0);
    gl.bindTexture(gl.TEXTURE_2D, this.mapTexture);
    gl.uniform1i(u.uMap, 0);
    gl.activeTexture(gl.TEXTURE7);
    gl.bindTexture(gl.TEXTURE_2D, this.mapTexture);
    gl.bindSampler(7, this.linearSampler);
    gl.uniform1i(u.uMapLinear, 7);
    gl.activeTexture(gl.TEXTURE1);
    const exactPass = pass && pass !== "fast" ? pass : null;
    gl.bindTexture(gl.TEXTURE_2D, exactPass ? exactPass.texture : null);
    gl.uniform1i(u.uUvPass, 1);
    gl.uniform1i(u.uLodMode, exactPass ? 0 : 1);
    gl.uniform1i(u.uLevels, this.textureFilter === "bilinear" ? Math.min(this.levels, 1) : this.levels);
    gl.uniform3fv(u.uLight, this.light.position);
    gl.uniform1i(u.uDirectional, this.light.directional ? 1 : 0);
    gl.uniform3fv(u.uLightColor, this.light.color);
    const m = this.material;
    gl.uniform3fv(u.uAlbedo, m.albedo);
    gl.uniform3fv(u.uSpecularColor, m.specular_color);
    gl.uniform1f(u.uAmbient, m.ambient);
    gl.uniform1f(u.uDiffuse, m.diffuse);
    gl.uniform1f(u.uSpecular, m.specular);
    gl.uniform1f(u.uShininess, m.shininess);
    for (const picture of this._pictures(width, height)) {
      gl.viewport(picture.x, 0, picture.width, height);
      gl.uniform1f(u.uGreen, picture.green);
      this._uniforms(p, this._view(picture.width, height), picture, height);
      if (pass === "fast") gl.drawElements(gl.TRIANGLES, this.vertexCount, gl.UNSIGNED_INT, 0);
      else gl.drawArrays(gl.TRIANGLES, 0, this.vertexCount);
    }
  }

  _eyeOutsideBounds() {
    const { centre, radius } = this.bounds;
    const d = this.camera.eye.map((e, i) => e - centre[i]);
    return Math.hypot(...d) > radius;
  }

  /** The canvas's full size: what its page (or a test) last gave it, whether or not an
   *  interactive frame has shrunk it since. */
  fullSize() {
    const canvas = this.canvas;
    const shrunk = this._shrunk;
    if (shrunk && (canvas.width !== shrunk.width || canvas.height !== shrunk.height)) {
      // resized by its page meanwhile: that size is the full one now
      canvas.style.width = shrunk.style[0];
      canvas.style.height = shrunk.style[1];
      this._shrunk = null;
    }
    return this._shrunk ? this._shrunk.full : { width: canvas.width, height: canvas.height };
  }

  /** Interactive frames draw straight into the canvas with its drawing buffer shrunk to
   *  ``interactiveScale`` of the full size; the canvas keeps its size on the page (its CSS box
   *  pinned while shrunk) and the browser scales it up, bilinear, as it composites the page.
   *  A pass of our own to scale it up, into a full-size buffer, took about half of the torus's
   *  drawing time (docs/studio.md, "The 3D view"). ``fast`` false restores the full size. */
  _shrink(fast) {
    const canvas = this.canvas;
    const full = this.fullSize();
    const scale = fast ? this.interactiveScale : 1;
    const width = Math.max(1, Math.round(full.width * scale));
    const height = Math.max(1, Math.round(full.height * scale));
    if (width === canvas.width && height === canvas.height) return;
    if (!this._shrunk) {
      const box = canvas.getBoundingClientRect();
      this._shrunk = { full, style: [canvas.style.width, canvas.style.height] };
      canvas.style.width = `${box.width}px`;
      canvas.style.height = `${box.height}px`;
    }
    canvas.width = width;
    canvas.height = height;
    if (width === full.width && height === full.height) {
      canvas.style.width = this._shrunk.style[0];
      canvas.style.height = this._shrunk.style[1];
      this._shrunk = null;
    } else {
      this._shrunk.width = width;
      this._shrunk.height = height;
    }
  }

  /** An interactive frame now and the exact one once nothing has changed for ``settleMs``. */
  redraw(settleMs = 150) {
    if (!this.scene) return;
    this.draw({ fast: true });
    clearTimeout(this._settle);
    this._settle = setTimeout(() => {
      this._settle = null;
      this.draw();
    }, settleMs);
  }

  _encode(linear) {
    return linear.map((c) => {
      const x = Math.min(Math.max(c, 0), 1);
      return x <= 0.0031308 ? 12.92 * x : 1.055 * Math.pow(x, 1 / 2.4) - 0.055;
    });
  }

  /** The canvas's pixels, RGBA8, row 0 at the top (like the image files), after a fresh exact
   *  frame, an interactive one (``fast``: at ``interactiveScale`` of the full size, as the
   *  canvas then holds it), or as they are (``draw: false``). */
  readPixels({ fast = false, draw = true } = {}) {
    const gl = this.gl;
    if (draw) this.draw({ fast });
    const width = this.canvas.width;
    const height = this.canvas.height;
    const raw = new Uint8Array(width * height * 4);
    gl.readPixels(0, 0, width, height, gl.RGBA, gl.UNSIGNED_BYTE, raw);
    const flipped = new Uint8Array(raw.length);
    const row = width * 4;
    for (let y = 0; y < height; y++) flipped.set(raw.subarray((height - 1 - y) * row, (height - y) * row), y * row);
    return flipped;
  }

  /** Pass 1's picture after a fresh frame: per pixel (u, v, hit, 0) as float32, row 0 at the top. */
  readUv() {
    const gl = this.gl;
    this.draw();
    const pass = this._ensurePass();
    if (!pass) return null;
    const width = this.canvas.width;
    const height = this.canvas.height;
    const raw = new Float32Array(width * height * 4);
    gl.bindFramebuffer(gl.FRAMEBUFFER, pass.framebuffer);
    gl.readPixels(0, 0, width, height, gl.RGBA, gl.FLOAT, raw);
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    const flipped = new Float32Array(raw.length);
    const row = width * 4;
    for (let y = 0; y < height; y++) flipped.set(raw.subarray((height - 1 - y) * row, (height - y) * row), y * row);
    return flipped;
  }

  /** ``readPixels`` as base64 (a compact way out of the page for tests). */
  pixelsBase64(options = {}) {
    const bytes = this.readPixels(options);
    let text = "";
    for (let i = 0; i < bytes.length; i += 0x8000) text += String.fromCharCode.apply(null, bytes.subarray(i, i + 0x8000));
    return btoa(text);
  }

  /** Frames per second over ``frames`` redraws, one per animation frame, the GPU finished at the
   *  end: the interactive frames (what orbiting shows), or with ``exact`` the exact frames. */
  measureFps(frames = 60, { exact = false } = {}) {
    const gl = this.gl;
    const probe = new Uint8Array(4);
    const frame = () => this.draw({ fast: !exact });
    // no exact frame from an earlier change (a load, a setter) inside the measured frames: while
    // the view really moves, each change re-arms that timer, so none is drawn mid-drag either
    clearTimeout(this._settle);
    this._settle = null;
    return new Promise((resolve) => {
      let count = -1;
      let start = 0;
      const step = () => {
        if (count === -1) {
          frame();
          gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, probe);
          start = performance.now();
          count = 0;
          requestAnimationFrame(step);
          return;
        }
        frame();
        count += 1;
        if (count < frames) {
          requestAnimationFrame(step);
          return;
        }
        gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, probe);
        const fps = (frames * 1000) / (performance.now() - start);
        if (!exact) this.redraw(0);
        resolve(fps);
      };
      requestAnimationFrame(step);
    });
  }

  // interaction: drag orbits, shift-drag moves the light, the wheel zooms

  _listen() {
    let last = null;
    this.canvas.addEventListener("pointerdown", (event) => {
      last = { x: event.clientX, y: event.clientY };
      this.canvas.setPointerCapture(event.pointerId);
    });
    this.canvas.addEventListener("pointerup", (event) => {
      last = null;
      this.canvas.releasePointerCapture(event.pointerId);
    });
    this.canvas.addEventListener("pointermove", (event) => {
      if (!last || !this.scene) return;
      const dx = event.clientX - last.x;
      const dy = event.clientY - last.y;
      last = { x: event.clientX, y: event.clientY };
      if (event.shiftKey) this.moveLight(dx * 0.01, dy * 0.01);
      else this.orbit(dx * 0.01, dy * 0.01);
    });
    this.canvas.addEventListener(
      "wheel",
      (event) => {
        if (!this.scene) return;
        event.preventDefault();
        this.zoom(Math.exp(event.deltaY * 0.001));
      },
      { passive: false },
    );
  }

  /** Turn ``v`` (relative to ``centre``) by yaw about up and pitch about the camera's right, away from the poles. */
  _turn(v, yaw, pitch) {
    const up = unit3(this.camera.up);
    let turned = rotate(v, up, -yaw);
    const right = unit3(cross3(unit3(sub(this.camera.target, this.camera.eye)), up));
    const pitched = rotate(turned, right, -pitch);
    const cosine = dot3(unit3(pitched), up);
    if (Math.abs(cosine) < 0.995) turned = pitched;
    return turned;
  }

  orbit(yaw, pitch) {
    const { eye, target } = this.camera;
    this.setCamera({ eye: add(target, this._turn(sub(eye, target), yaw, pitch)) });
  }

  zoom(factor) {
    const { eye, target } = this.camera;
    this.setCamera({ eye: add(target, scale3(sub(eye, target), factor)) });
  }

  moveLight(yaw, pitch) {
    if (this.light.directional) {
      this.setLight({ position: this._turn(this.light.position, yaw, pitch) });
    } else {
      const centre = this.bounds.centre;
      this.setLight({ position: add(centre, this._turn(sub(this.light.position, centre), yaw, pitch)) });
    }
  }
}
