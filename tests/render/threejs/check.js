// Load a fishmocap .glb with three.js's GLTFLoader, report what three.js sees, play the
// animation with an AnimationMixer to given output frames and read back the world-space
// vertex positions three.js computes (morph targets + node transform, on the CPU), and
// render one frame with WebGL. Driven by tests/render/test_gltf_threejs.py.
import * as THREE from "three";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";

export async function fishCheck({ url, fps, frames, render }) {
  const gltf = await new GLTFLoader().loadAsync(url);
  const meshes = [];
  gltf.scene.traverse((o) => { if (o.isMesh) meshes.push(o); });
  const mesh = meshes[0];
  const geom = mesh.geometry;
  const clip = gltf.animations[0];
  const report = {
    revision: THREE.REVISION,
    meshes: meshes.length,
    meshName: mesh.name,
    vertexCount: geom.attributes.position.count,
    indexCount: geom.index ? geom.index.count : null,
    hasUv: "uv" in geom.attributes,
    morphTargets: (geom.morphAttributes.position || []).length,
    morphTargetsRelative: geom.morphTargetsRelative,
    morphNames: Object.keys(mesh.morphTargetDictionary || {}),
    influences: (mesh.morphTargetInfluences || []).length,
    material: mesh.material.type,
    hasMap: !!mesh.material.map,
    transparent: mesh.material.transparent,
    doubleSided: mesh.material.side === THREE.DoubleSide,
    clips: gltf.animations.length,
    clipName: clip ? clip.name : null,
    duration: clip ? clip.duration : null,
    tracks: clip ? clip.tracks.map((t) => ({
      name: t.name,
      type: t.ValueTypeName,
      keys: t.times.length,
      valueSize: t.getValueSize(),
      maxKeyTimeError: Math.max(...Array.from(t.times, (x, k) => Math.abs(x - k / fps))),
    })) : [],
    extras: gltf.scene.userData,
  };

  // play: one action, clamped at the end so the last key is reachable
  const mixer = new THREE.AnimationMixer(gltf.scene);
  const action = mixer.clipAction(clip);
  action.setLoop(THREE.LoopOnce, 1);
  action.clampWhenFinished = true;
  const seek = (t) => { // reset: a clamped, finished LoopOnce action is paused
    action.reset();
    action.play();
    mixer.setTime(t);
  };
  const v = new THREE.Vector3();
  const n = geom.attributes.position.count;
  const frameVertices = {};
  for (const k of frames) {
    seek(k / fps);
    gltf.scene.updateMatrixWorld(true);
    const out = new Float32Array(3 * n);
    for (let i = 0; i < n; i++) {
      mesh.getVertexPosition(i, v); // base + Σ influence × target (relative)
      mesh.localToWorld(v);
      out[3 * i] = v.x; out[3 * i + 1] = v.y; out[3 * i + 2] = v.z;
    }
    frameVertices[k] = Array.from(out);
  }
  report.frameVertices = frameVertices;

  if (render) {
    // WebGL: orthographic top view of the world rectangle, as the fishmocap renders
    const { width, height, halfW, halfH, frame } = render;
    const canvas = document.getElementById("view");
    canvas.width = width; canvas.height = height;
    let renderer;
    try {
      renderer = new THREE.WebGLRenderer({ canvas, antialias: false, preserveDrawingBuffer: true });
    } catch (e) {
      report.webgl = { unavailable: String(e) };
      return report;
    }
    renderer.setPixelRatio(1);
    renderer.setSize(width, height, false);
    renderer.setClearColor(0xffffff, 1);
    const camera = new THREE.OrthographicCamera(-halfW, halfW, halfH, -halfH, -10, 10);
    camera.position.set(0, 0, 5);
    camera.lookAt(0, 0, 0);
    const scene = new THREE.Scene();
    scene.add(gltf.scene);
    seek(frame / fps);
    renderer.render(scene, camera);
    const gl = renderer.getContext();
    const px = new Uint8Array(width * height * 4);
    gl.readPixels(0, 0, width, height, gl.RGBA, gl.UNSIGNED_BYTE, px); // bottom row first
    const dbg = gl.getExtension("WEBGL_debug_renderer_info");
    let bin = "";
    for (let i = 0; i < px.length; i += 0x8000) bin += String.fromCharCode(...px.subarray(i, i + 0x8000));
    report.webgl = {
      renderer: gl.getParameter(dbg ? dbg.UNMASKED_RENDERER_WEBGL : gl.RENDERER),
      version: gl.getParameter(gl.VERSION),
      pixels: btoa(bin),
      error: gl.getError(),
    };
    renderer.dispose();
  }
  return report;
}
