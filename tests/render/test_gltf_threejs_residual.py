"""three.js plays the skinned layout (morph targets + residual joints) of a fold-guard swim.

Same page and harness as ``test_gltf_threejs.py`` (GLTFLoader + AnimationMixer in headless
chromium, three pinned, served from 127.0.0.1). The export is a 2 s generated swim with
fold-guard frames, where morph targets alone are > 0.1 % of the body length off; three.js
must put every vertex within 0.1 % at the worst of those frames (and others), and its WebGL
picture of that frame must match ours. Skipped like the other three.js test.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.render.test_gltf import reconstruct
from tests.render.test_gltf_threejs import RENDER_SIZE, REPO, _chromium, page_config, run_page, serve_page

pytestmark = [pytest.mark.browser, pytest.mark.slow]


@pytest.fixture(scope="module")
def residual_report(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    exe = _chromium()
    if exe is None:
        pytest.skip("chromium not found (apt-get install chromium, or set FISHMOCAP_CHROMIUM)")
    from fishmocap.render.gltf import export_glb
    from fishmocap.retarget.twolevel import retarget_motion
    from fishmocap.synth import generate_fish_video
    from fishmocap.target.build import build_model

    tmp = tmp_path_factory.mktemp("glb-threejs-residual")
    model = build_model(REPO / "src" / "fishmocap" / "data" / "cartoon_fish.png", density=0.3)
    truth = generate_fish_video(tmp / "v.mp4", width=320, height=192, seconds=2, seed=3).truth
    anim = retarget_motion(truth, model, interp=5, progress=False)
    info = export_glb(model, anim, tmp / "fish.glb")
    assert info.n_joints > 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        export_glb(model, anim, tmp / "pca.glb", residual_joints=False)
    body = model.skeleton.body_len
    n = anim.n_frames
    errs = {
        k: float(np.linalg.norm(reconstruct(tmp / "pca.glb", k)[:, :2] - anim.vertices[k], axis=1).max())
        for k in range(0, n, 5)
    }
    worst = max(errs, key=errs.get)
    assert errs[worst] > 1e-3 * body  # morph targets alone miss this frame
    frames = [worst, n - 1, 0, n // 2]

    with serve_page(tmp / "fish.glb") as url:
        report = run_page(exe, url, page_config(anim, frames, worst), timeout_ms=30_000)
    return {
        "report": report,
        "model": model,
        "anim": anim,
        "info": info,
        "frames": frames,
        "worst": worst,
        "pca_error": errs[worst] / body,
    }


def test_three_plays_residual_joints(residual_report: dict[str, Any]) -> None:
    from fishmocap.render.gltf import glb_world_mapping

    r, model, anim, info = (residual_report[k] for k in ("report", "model", "anim", "info"))
    assert r["meshes"] == 1 and r["vertexCount"] == model.n_vertices
    assert r["morphTargets"] == info.n_targets == r["influences"]
    tracks = {t["name"]: t for t in r["tracks"]}
    n = anim.n_frames
    main = [t for t in r["tracks"] if t["name"].endswith(("quaternion", "morphTargetInfluences"))]
    assert len(main) == 2 and all(t["keys"] == n and t["maxKeyTimeError"] < 1e-5 for t in main)
    # the root's position + quaternion, the weights, one position track per residual joint
    assert len(tracks) == 3 + info.n_joints
    scale, offset = glb_world_mapping(tuple(anim.world_size), 1e-3)
    body = float(model.skeleton.body_len) * 1e-3
    errs = {}
    for k in residual_report["frames"]:
        got = np.asarray(r["frameVertices"][str(k)], np.float64).reshape(-1, 3)
        want = np.zeros((model.n_vertices, 3))
        want[:, :2] = anim.vertices[k]
        errs[k] = float(np.linalg.norm(got - (want * scale + offset), axis=1).max()) / body
    print(
        f"three.js vertex error (fraction of BL) {errs}; morph targets alone at frame "
        f"{residual_report['worst']}: {residual_report['pca_error']:.2e}"
    )
    assert max(errs.values()) < 1e-3, errs
    assert max(errs.values()) <= info.max_error_fraction + 1e-5, errs


def test_three_webgl_render_of_a_fold_frame(residual_report: dict[str, Any], tmp_path: Path) -> None:
    import base64

    from PIL import Image

    from fishmocap.render.gl import Renderer

    r, model, anim = (residual_report[k] for k in ("report", "model", "anim"))
    gl = r["webgl"]
    if "unavailable" in gl:
        pytest.skip(f"no WebGL in this chromium: {gl['unavailable']}")
    assert gl["error"] == 0, gl
    w, h = RENDER_SIZE
    px = np.frombuffer(base64.b64decode(gl["pixels"]), np.uint8).reshape(h, w, 4)[::-1]
    rgb = px[:, :, :3].astype(np.int16)
    covered = np.abs(rgb - 255).max(axis=2) > 24
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        rr = Renderer(model, size=RENDER_SIZE, world_size=anim.world_size, background=(255, 255, 255))
        try:
            ours = rr.render(anim.vertices[residual_report["worst"]])
        finally:
            rr.close()
    ref = ours[:, :, :3].astype(np.int16)
    ref_cov = np.abs(ref - 255).max(axis=2) > 24
    iou = (covered & ref_cov).sum() / max(1, (covered | ref_cov).sum())
    colour = float(np.abs(rgb - ref)[covered | ref_cov].mean())
    pair = tmp_path / "threejs_above_ours_below.png"
    Image.fromarray(np.concatenate([px[:, :, :3], ours[:, :, :3]], axis=0)).save(pair)
    print(f"WebGL ({gl['renderer']}) skinned fold frame: IoU {iou:.3f}, mean |dRGB| {colour:.2f}")
    assert covered.sum() > 500
    assert iou > 0.95, f"coverage IoU {iou:.3f}, see {pair}"
    assert colour < 8, f"mean |dRGB| {colour:.2f}, see {pair}"
