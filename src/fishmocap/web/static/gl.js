// fishmocap editor: draws the retargeted model in the browser from server-sent vertices.
// WebGL (2, else 1) with the model's texture, per-vertex colours or flat shading; a
// canvas-2D fallback (affine-textured triangles) where WebGL is unavailable.
// World coordinates: x right, y down (source px × k), z toward the viewer.
"use strict";

const VS = `
attribute vec3 a_pos; attribute vec2 a_uv; attribute vec4 a_col;
uniform vec4 u_view;      // x0, y0, w, h of the visible world rectangle
uniform float u_zscale;
varying vec2 v_uv; varying vec4 v_col; varying vec3 v_world;
void main() {
  v_uv = a_uv; v_col = a_col; v_world = a_pos;
  gl_Position = vec4((a_pos.x - u_view.x) / u_view.z * 2.0 - 1.0,
                     1.0 - (a_pos.y - u_view.y) / u_view.w * 2.0,
                     -a_pos.z * u_zscale, 1.0);
}`;
const FS = `
#ifdef GL_OES_standard_derivatives
#extension GL_OES_standard_derivatives : enable
#endif
precision mediump float;
uniform sampler2D u_tex; uniform int u_mode;   // 0 texture, 1 vertex colour, 2 flat
varying vec2 v_uv; varying vec4 v_col; varying vec3 v_world;
void main() {
  vec4 c;
  if (u_mode == 0) { c = texture2D(u_tex, v_uv); if (c.a < 0.02) discard; }
  else if (u_mode == 1) { c = v_col; }
  else { c = vec4(0.55, 0.62, 0.7, 1.0); }
  if (u_mode != 0) {
#ifdef GL_OES_standard_derivatives
    vec3 n = normalize(cross(dFdx(v_world), dFdy(v_world)));
    float shade = 0.35 + 0.65 * abs(n.z);
    c.rgb *= shade;
#endif
  }
  gl_FragColor = c;
}`;

class MeshView {
  /** @param {HTMLCanvasElement} canvas */
  constructor(canvas) {
    this.canvas = canvas;
    this.view = [0, 0, 1, 1];
    this.mesh = null;
    this.positions = null;
    this.drawCount = 0;
    const opts = { premultipliedAlpha: false, preserveDrawingBuffer: true, antialias: true };
    this.gl = canvas.getContext("webgl", opts) || canvas.getContext("experimental-webgl", opts);
    this.backend = this.gl ? "webgl" : "canvas2d";
    if (this.gl) this._initGL(); else this.ctx = canvas.getContext("2d");
  }

  _initGL() {
    const gl = this.gl;
    this.extDeriv = gl.getExtension("OES_standard_derivatives");
    this.extUint = gl.getExtension("OES_element_index_uint");
    const compile = (type, src) => {
      const s = gl.createShader(type);
      gl.shaderSource(s, src); gl.compileShader(s);
      if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
      return s;
    };
    const p = gl.createProgram();
    gl.attachShader(p, compile(gl.VERTEX_SHADER, VS));
    gl.attachShader(p, compile(gl.FRAGMENT_SHADER, FS));
    gl.linkProgram(p);
    if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(p));
    this.prog = p;
    this.loc = {
      pos: gl.getAttribLocation(p, "a_pos"), uv: gl.getAttribLocation(p, "a_uv"),
      col: gl.getAttribLocation(p, "a_col"), view: gl.getUniformLocation(p, "u_view"),
      zscale: gl.getUniformLocation(p, "u_zscale"), mode: gl.getUniformLocation(p, "u_mode"),
      tex: gl.getUniformLocation(p, "u_tex"),
    };
    this.buf = { pos: gl.createBuffer(), uv: gl.createBuffer(), col: gl.createBuffer(), idx: gl.createBuffer() };
  }

  /** Set the model: {dims, triangles, uvs, colors}, and its texture (an Image or null). */
  setMesh(mesh, image) {
    const nv = mesh.vertices.length / mesh.dims;
    this.mesh = { nv, dims: mesh.dims, tris: mesh.triangles, uvs: mesh.uvs, colors: mesh.colors };
    this.image = image || null;
    this.mode = image && mesh.uvs ? 0 : mesh.colors ? 1 : 2;
    let zmax = 1;
    if (mesh.dims === 3) for (let i = 2; i < mesh.vertices.length; i += 3) zmax = Math.max(zmax, Math.abs(mesh.vertices[i]));
    this.zscale = 1 / (zmax * 4);
    if (!this.gl) return;
    const gl = this.gl;
    const big = nv > 65535;
    if (big && !this.extUint) throw new Error("this browser cannot draw meshes over 65535 vertices");
    this.indexType = big ? gl.UNSIGNED_INT : gl.UNSIGNED_SHORT;
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, this.buf.idx);
    gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, big ? new Uint32Array(mesh.triangles) : new Uint16Array(mesh.triangles), gl.STATIC_DRAW);
    gl.bindBuffer(gl.ARRAY_BUFFER, this.buf.uv);
    gl.bufferData(gl.ARRAY_BUFFER, mesh.uvs ? new Float32Array(mesh.uvs) : new Float32Array(nv * 2), gl.STATIC_DRAW);
    gl.bindBuffer(gl.ARRAY_BUFFER, this.buf.col);
    const col = new Uint8Array(nv * 4).fill(200);
    if (mesh.colors) col.set(mesh.colors);
    gl.bufferData(gl.ARRAY_BUFFER, col, gl.STATIC_DRAW);
    gl.bindBuffer(gl.ARRAY_BUFFER, this.buf.pos);
    gl.bufferData(gl.ARRAY_BUFFER, nv * 3 * 4, gl.DYNAMIC_DRAW);
    if (this.tex) gl.deleteTexture(this.tex);
    this.tex = null;
    if (image) {
      this.tex = gl.createTexture();
      gl.bindTexture(gl.TEXTURE_2D, this.tex);
      gl.pixelStorei(gl.UNPACK_FLIP_Y_WEBGL, false);
      gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA, gl.RGBA, gl.UNSIGNED_BYTE, image);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.LINEAR);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.LINEAR);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
    }
  }

  /** New vertex positions: flat array of V × dims world coordinates. */
  setVertices(flat, dims) {
    const nv = this.mesh.nv;
    if (flat.length !== nv * dims) throw new Error(`expected ${nv * dims} coordinates, got ${flat.length}`);
    const p = this.positions && this.positions.length === nv * 3 ? this.positions : new Float32Array(nv * 3);
    if (dims === 3) p.set(flat);
    else for (let i = 0, j = 0; i < nv; i++, j += 2) { p[3 * i] = flat[j]; p[3 * i + 1] = flat[j + 1]; p[3 * i + 2] = 0; }
    this.positions = p;
    if (this.gl) {
      const gl = this.gl;
      gl.bindBuffer(gl.ARRAY_BUFFER, this.buf.pos);
      gl.bufferSubData(gl.ARRAY_BUFFER, 0, p);
    }
  }

  setView(x0, y0, w, h) { this.view = [x0, y0, w, h]; }

  _resize() {
    const c = this.canvas, dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(c.clientWidth * dpr)), h = Math.max(1, Math.round(c.clientHeight * dpr));
    if (c.width !== w || c.height !== h) { c.width = w; c.height = h; }
  }

  draw() {
    this._resize();
    this.drawCount++;
    if (!this.gl) return this._draw2d();
    const gl = this.gl;
    gl.viewport(0, 0, this.canvas.width, this.canvas.height);
    gl.clearColor(1, 1, 1, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    if (!this.mesh || !this.positions) return;
    gl.useProgram(this.prog);
    gl.enable(gl.BLEND); gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
    if (this.mesh.dims === 3) gl.enable(gl.DEPTH_TEST); else gl.disable(gl.DEPTH_TEST);
    const bind = (buf, loc, size, type, norm) => {
      if (loc < 0) return;
      gl.bindBuffer(gl.ARRAY_BUFFER, buf); gl.enableVertexAttribArray(loc);
      gl.vertexAttribPointer(loc, size, type, norm, 0, 0);
    };
    bind(this.buf.pos, this.loc.pos, 3, gl.FLOAT, false);
    bind(this.buf.uv, this.loc.uv, 2, gl.FLOAT, false);
    bind(this.buf.col, this.loc.col, 4, gl.UNSIGNED_BYTE, true);
    gl.uniform4f(this.loc.view, ...this.view);
    gl.uniform1f(this.loc.zscale, this.zscale);
    gl.uniform1i(this.loc.mode, this.mode);
    gl.activeTexture(gl.TEXTURE0);
    gl.bindTexture(gl.TEXTURE_2D, this.tex);
    gl.uniform1i(this.loc.tex, 0);
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, this.buf.idx);
    gl.drawElements(gl.TRIANGLES, this.mesh.tris.length, this.indexType, 0);
  }

  _draw2d() {
    const ctx = this.ctx, c = this.canvas;
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, c.width, c.height);
    if (!this.mesh || !this.positions) return;
    const [x0, y0, w, h] = this.view, sx = c.width / w, sy = c.height / h;
    const P = this.positions, T = this.mesh.tris, uv = this.mesh.uvs, img = this.image;
    const iw = img ? img.naturalWidth || img.width : 1, ih = img ? img.naturalHeight || img.height : 1;
    for (let t = 0; t < T.length; t += 3) {
      const a = T[t], b = T[t + 1], d = T[t + 2];
      const ax = (P[3 * a] - x0) * sx, ay = (P[3 * a + 1] - y0) * sy;
      const bx = (P[3 * b] - x0) * sx, by = (P[3 * b + 1] - y0) * sy;
      const dx = (P[3 * d] - x0) * sx, dy = (P[3 * d + 1] - y0) * sy;
      ctx.save();
      ctx.beginPath(); ctx.moveTo(ax, ay); ctx.lineTo(bx, by); ctx.lineTo(dx, dy); ctx.closePath();
      if (img && uv) {
        // affine map from texture pixels (u, v) to screen (x, y) through the triangle
        const u0 = uv[2 * a] * iw, v0 = uv[2 * a + 1] * ih, u1 = uv[2 * b] * iw, v1 = uv[2 * b + 1] * ih;
        const u2 = uv[2 * d] * iw, v2 = uv[2 * d + 1] * ih;
        const det = (u1 - u0) * (v2 - v0) - (u2 - u0) * (v1 - v0);
        if (Math.abs(det) < 1e-9) { ctx.restore(); continue; }
        const m11 = ((bx - ax) * (v2 - v0) - (dx - ax) * (v1 - v0)) / det;
        const m12 = ((dx - ax) * (u1 - u0) - (bx - ax) * (u2 - u0)) / det;
        const m21 = ((by - ay) * (v2 - v0) - (dy - ay) * (v1 - v0)) / det;
        const m22 = ((dy - ay) * (u1 - u0) - (by - ay) * (u2 - u0)) / det;
        ctx.clip();
        ctx.setTransform(m11, m21, m12, m22, ax - m11 * u0 - m12 * v0, ay - m21 * u0 - m22 * v0);
        ctx.drawImage(img, 0, 0);
      } else {
        ctx.fillStyle = "#8c9eb3"; ctx.strokeStyle = "#6a7b8f"; ctx.fill(); ctx.stroke();
      }
      ctx.restore();
    }
  }
}
window.MeshView = MeshView;
