// Height → normal in the page: a WebGL 2 fragment shader doing what the library's default does
// (Sobel 3×3, wrap border, RGB 8-bit encoding), for the bench's comparison with the server path
// (normaltools/bench/studio.py). The server stays the exact reference: the bench reads these
// pixels back and counts how far they are from height_to_normal_map's.
//
//   ∂h/∂col = Σ_r w_r (h[r, c+1] − h[r, c−1]) / 8,  w = (1, 2, 1) over rows r−1, r, r+1
//   ∂h/∂row likewise across columns; n = normalize(−s ∂h/∂col, +s ∂h/∂row, 1) (OpenGL, green up;
//   DirectX negates n.y; invert negates s); texel = round(255 (n/2 + 1/2)), alpha 255.
// Rows are image rows (row 0 at the top): the quad is drawn so that gl_FragCoord.y = H − row − ½.

const VERTEX = `#version 300 es
in vec2 corner;
void main() { gl_Position = vec4(corner, 0.0, 1.0); }`;

// The eight neighbours once each; the sampler's REPEAT wrap is the wrap border (NEAREST at texel
// centres reads texels exactly).
const FRAGMENT = `#version 300 es
precision highp float;
uniform highp sampler2D heights;
uniform vec2 texel;       // 1 / (width, height)
uniform float strength;   // signed: −s when the height is inverted
uniform float ySign;      // +1 OpenGL, −1 DirectX
out vec4 colour;
float h(vec2 centre, float dc, float dr) { return texture(heights, centre + vec2(dc, dr) * texel).r; }
void main() {
  vec2 size = 1.0 / texel;
  vec2 centre = vec2(gl_FragCoord.x, size.y - gl_FragCoord.y) * texel;  // (col, row) + ½, over size
  float nw = h(centre, -1.0, -1.0), n = h(centre, 0.0, -1.0), ne = h(centre, 1.0, -1.0);
  float w = h(centre, -1.0, 0.0), e = h(centre, 1.0, 0.0);
  float sw = h(centre, -1.0, 1.0), s = h(centre, 0.0, 1.0), se = h(centre, 1.0, 1.0);
  float dcol = ((ne - nw) + 2.0 * (e - w) + (se - sw)) / 8.0;
  float drow = ((sw - nw) + 2.0 * (s - n) + (se - ne)) / 8.0;
  vec3 normal = normalize(vec3(-strength * dcol, ySign * strength * drow, 1.0));
  colour = vec4(floor(255.0 * (normal * 0.5 + 0.5) + 0.5) / 255.0, 1.0);
}`;

function compile(gl, kind, source) {
  const shader = gl.createShader(kind);
  gl.shaderSource(shader, source);
  gl.compileShader(shader);
  if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(shader));
  return shader;
}

export class HeightGL {
  /** A WebGL 2 context on ``canvas`` (its size becomes the height map's). */
  constructor(canvas) {
    const gl = canvas.getContext("webgl2", { antialias: false, preserveDrawingBuffer: true });
    if (!gl) throw new Error("WebGL 2 is not available");
    this.canvas = canvas;
    this.gl = gl;
    const program = gl.createProgram();
    gl.attachShader(program, compile(gl, gl.VERTEX_SHADER, VERTEX));
    gl.attachShader(program, compile(gl, gl.FRAGMENT_SHADER, FRAGMENT));
    gl.linkProgram(program);
    if (!gl.getProgramParameter(program, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(program));
    this.program = program;
    gl.useProgram(program);
    const buffer = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, buffer);
    gl.bufferData(gl.ARRAY_BUFFER, new Float32Array([-1, -1, 1, -1, -1, 1, 1, 1]), gl.STATIC_DRAW);
    const corner = gl.getAttribLocation(program, "corner");
    gl.enableVertexAttribArray(corner);
    gl.vertexAttribPointer(corner, 2, gl.FLOAT, false, 0, 0);
    this.strength = gl.getUniformLocation(program, "strength");
    this.ySign = gl.getUniformLocation(program, "ySign");
    this.texel = gl.getUniformLocation(program, "texel");
    this.probe = new Uint8Array(4);
  }

  /** The height field, row 0 first (image order), as one float channel: uploaded once. */
  setHeights(values, width, height) {
    const gl = this.gl;
    this.canvas.width = width;
    this.canvas.height = height;
    const texture = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, texture);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, gl.REPEAT);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl.REPEAT);
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.R32F, width, height, 0, gl.RED, gl.FLOAT, values);
    gl.viewport(0, 0, width, height);
    gl.uniform2f(this.texel, 1 / width, 1 / height);
  }

  /** Draw the map of these settings and wait until the GPU (SwiftShader) has finished it. */
  draw({ strength = 8, y = "opengl", invert_height = false } = {}) {
    const gl = this.gl;
    gl.uniform1f(this.strength, invert_height ? -strength : strength);
    gl.uniform1f(this.ySign, y === "directx" ? -1 : 1);
    gl.drawArrays(gl.TRIANGLE_STRIP, 0, 4);
    // finish() may return before SwiftShader has run the draw; reading a texel back cannot
    gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, this.probe);
  }

  /** The drawn map as RGBA8, row 0 at the top (image order). */
  texels() {
    const gl = this.gl;
    const { width, height } = this.canvas;
    const flipped = new Uint8Array(width * height * 4);
    gl.readPixels(0, 0, width, height, gl.RGBA, gl.UNSIGNED_BYTE, flipped);
    const rows = new Uint8Array(flipped.length);
    const stride = width * 4;
    for (let r = 0; r < height; r += 1) rows.set(flipped.subarray((height - 1 - r) * stride, (height - r) * stride), r * stride);
    return rows;
  }
}
