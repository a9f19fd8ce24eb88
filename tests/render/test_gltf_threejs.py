"""Our .glb plays in three.js (issue 4): GLTFLoader + AnimationMixer in headless chromium.

A picture model and a short synthetic swim are exported with ``export_glb``; the page in
``tests/render/threejs/`` loads the file with three.js's own ``GLTFLoader`` (three from the
npm registry, pinned, cached in ``tests/render/threejs/.cache/``, git-ignored; no CDN) and

* reports what three.js sees: one mesh with the model's vertex and index counts, the morph
  targets and their names, one ``AnimationClip`` lasting ``(N − 1) / fps`` whose position,
  quaternion and morph-influence tracks have one key per output frame at ``k / fps``;
* drives an ``AnimationMixer`` to output frames k and returns the world-space vertex
  positions three.js computes on the CPU (``mesh.getVertexPosition`` applies the morph
  influences, ``localToWorld`` the animated node transform); they must match
  ``animation.vertices[k]`` mapped into glTF metres (``glb_world_mapping``) within 0.1 %
  of the body length (the export's own tolerance is 0.05 %);
* renders one frame with WebGL (orthographic top view of the world rectangle) and
  compares it with our own renderer's picture of the same frame (coverage IoU, colour).

Skipped, with the reason, when playwright, chromium, node/npm or the three package can't
be had. Everything is served from 127.0.0.1; other requests are refused.
"""

from __future__ import annotations

import base64
import contextlib
import functools
import json
import os
import re
import shutil
import subprocess
import threading
import warnings
from collections.abc import Iterator
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytestmark = [pytest.mark.browser, pytest.mark.slow]

THREE_VERSION = "0.187.0"  # pinned; the page uses only GLTFLoader, AnimationMixer, WebGLRenderer
HERE = Path(__file__).resolve().parent
PAGE_DIR = HERE / "threejs"
CACHE = PAGE_DIR / ".cache"  # npm --prefix: .cache/node_modules/three (git-ignored)
REPO = HERE.parents[1]
RENDER_SIZE = (480, 288)  # the world rectangle (aspect 5:3) fills this canvas

CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--use-gl=swiftshader",
    "--enable-unsafe-swiftshader",
]


def _chromium() -> str | None:
    for c in (
        os.environ.get("FISHMOCAP_CHROMIUM"),
        "/usr/bin/chromium",
        shutil.which("chromium"),
        shutil.which("chromium-browser"),
    ):
        if c and Path(c).is_file():
            return c
    return None


def _installed(root: Path) -> bool:
    pkg = root / "node_modules" / "three" / "package.json"
    try:
        return json.loads(pkg.read_text())["version"] == THREE_VERSION
    except (OSError, ValueError, KeyError):
        return False


def three_dir() -> Path:
    """The pinned three package: installed once into CACHE with npm, then reused."""
    if _installed(CACHE):
        return CACHE / "node_modules" / "three"
    npm = shutil.which("npm")
    if npm is None:
        pytest.skip(f"npm not found: cannot install three@{THREE_VERSION}")
    tmp = CACHE.with_name(f".cache.tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        cmd = [
            npm,
            "install",
            "--no-audit",
            "--no-fund",
            "--prefer-offline",
            "--fetch-retries=0",
            "--fetch-timeout=15000",
            "--prefix",
            str(tmp),
            f"three@{THREE_VERSION}",
        ]
        try:
            r = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
        except subprocess.TimeoutExpired:
            pytest.skip(f"npm install three@{THREE_VERSION}: timed out (no registry?)")
        if r.returncode != 0 or not _installed(tmp):
            lines = (r.stderr or r.stdout).strip().splitlines()
            why = [ln for ln in lines if " code " in ln or "errno" in ln.lower()] or lines[:2]
            pytest.skip(f"npm install three@{THREE_VERSION} failed: {' | '.join(why[:2])}")
        if not _installed(CACHE):  # another run may have finished first
            shutil.rmtree(CACHE, ignore_errors=True)
            try:
                tmp.rename(CACHE)
            except OSError:
                pass
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if not _installed(CACHE):
        pytest.skip(f"three@{THREE_VERSION} could not be placed in {CACHE}")
    return CACHE / "node_modules" / "three"


class _Handler(SimpleHTTPRequestHandler):
    """The page and module from PAGE_DIR, /three/… from the npm cache, /fish.glb."""

    def __init__(self, *args: Any, three: Path, glb: Path, **kw: Any) -> None:
        self._three, self._glb = three, glb
        super().__init__(*args, directory=str(PAGE_DIR), **kw)

    def translate_path(self, path: str) -> str:
        clean = path.split("?", 1)[0].split("#", 1)[0]
        if clean == "/fish.glb":
            return str(self._glb)
        if clean.startswith("/three/"):
            base = self._three.resolve()
            p = (base / clean[len("/three/") :]).resolve()
            return str(p) if p.is_relative_to(base) else str(base / "missing")
        if clean in ("/", "/index.html", "/check.js"):
            return super().translate_path(clean)
        return str(PAGE_DIR / "missing")

    def log_message(self, format: str, *args: Any) -> None:  # quiet
        pass


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    from fishmocap.render.gltf import export_glb
    from fishmocap.retarget.twolevel import retarget_motion
    from fishmocap.synth import generate_fish_video
    from fishmocap.target.build import build_model

    tmp = tmp_path_factory.mktemp("glb-threejs")
    model = build_model(REPO / "src" / "fishmocap" / "data" / "cartoon_fish.png", density=0.3)
    truth = generate_fish_video(tmp / "v.mp4", width=320, height=192, seconds=1, seed=1).truth
    anim = retarget_motion(truth, model, interp=1, progress=False)
    info = export_glb(model, anim, tmp / "fish.glb")
    return {"model": model, "anim": anim, "info": info, "glb": tmp / "fish.glb"}


@pytest.fixture(scope="module")
def browser_exe() -> str:
    """Skip (before any npm work) when there is no browser to drive."""
    pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    exe = _chromium()
    if exe is None:
        pytest.skip("chromium not found (apt-get install chromium, or set FISHMOCAP_CHROMIUM)")
    return exe


@contextlib.contextmanager
def serve_page(glb: Path) -> Iterator[str]:
    """The test page, three.js and ``glb`` served from 127.0.0.1; yields the page's URL."""
    handler = functools.partial(_Handler, three=three_dir(), glb=glb)
    srv = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    t = threading.Thread(target=srv.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
    t.start()
    try:
        yield f"http://127.0.0.1:{srv.server_address[1]}/"
    finally:
        srv.shutdown()
        srv.server_close()
        t.join(5)


def page_config(anim: Any, frames: list[int], render_frame: int) -> dict[str, Any]:
    """``window.fishCheck``'s input: the frames to sample and the one to draw."""
    s = 1e-3  # export_glb's default metres_per_unit
    w, h = anim.world_size
    return {
        "url": "/fish.glb",
        "fps": float(anim.fps),
        "frames": frames,
        "render": {
            "width": RENDER_SIZE[0],
            "height": RENDER_SIZE[1],
            "halfW": 0.5 * w * s,
            "halfH": 0.5 * h * s,
            "frame": render_frame,
        },
    }


def run_page(exe: str, url: str, cfg: dict[str, Any], *, timeout_ms: int) -> dict[str, Any]:
    """Open the page in headless chromium (nothing but 127.0.0.1 reachable) and return
    ``window.fishCheck(cfg)``; no page error or console error may occur."""
    from playwright import sync_api

    errors: list[str] = []
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
        try:
            pg = browser.new_page()
            pg.on("pageerror", lambda e: errors.append(f"pageerror: {e}"))
            pg.on("console", lambda m: errors.append(f"console: {m.text}") if m.type == "error" else None)
            pg.route(re.compile(r"^(?!http://127\.0\.0\.1:).*"), lambda route: route.abort())
            pg.set_default_timeout(timeout_ms)
            pg.goto(url)
            pg.wait_for_function("window.fishReady === true")
            report = pg.evaluate("cfg => window.fishCheck(cfg)", cfg)
        finally:
            browser.close()
    assert errors == [], errors
    return report


@pytest.fixture(scope="module")
def page_url(browser_exe: str, exported: dict[str, Any]) -> Iterator[str]:
    with serve_page(exported["glb"]) as url:
        yield url


@pytest.fixture(scope="module")
def three_report(browser_exe: str, exported: dict[str, Any], page_url: str) -> dict[str, Any]:
    """Everything the page reports (one browser session for all the checks)."""
    anim = exported["anim"]
    n = anim.vertices.shape[0]
    # the last key first, then back to the start: the mixer seeks both ways
    frames = [n - 1, 0, 1, n // 3, n // 2, (2 * n) // 3]
    cfg = page_config(anim, frames, n // 2)
    report = run_page(browser_exe, page_url, cfg, timeout_ms=20_000)
    report["frames"] = frames
    report["cfg"] = cfg
    return report


def test_three_loads_mesh_morphs_and_clip(exported: dict[str, Any], three_report: dict[str, Any]) -> None:
    model, anim, info = exported["model"], exported["anim"], exported["info"]
    r = three_report
    n = anim.vertices.shape[0]
    assert r["revision"] == THREE_VERSION.split(".")[1]
    # scene, node and mesh are all called "fish": three.js makes the node's name unique
    assert r["meshes"] == 1 and r["meshName"] in ("fish", "fish_1")
    assert r["vertexCount"] == model.n_vertices
    assert r["indexCount"] == 3 * len(model.triangles)
    assert r["hasUv"] and r["hasMap"] and r["doubleSided"]
    assert r["material"] == "MeshBasicMaterial"  # KHR_materials_unlit understood
    assert r["transparent"]  # the picture's alpha → alphaMode BLEND
    assert info.n_targets > 0
    assert r["morphTargets"] == info.n_targets == r["influences"]
    assert r["morphTargetsRelative"] is True
    assert r["morphNames"] == [f"pca_{j:02d}" for j in range(info.n_targets)]
    assert r["extras"]["fishmocap"]["frames"] == n

    assert r["clips"] == 1 and r["clipName"] == "fish-swim"
    assert r["duration"] == pytest.approx((n - 1) / anim.fps, abs=1e-5)
    tracks = {t["name"].rsplit(".", 1)[-1]: t for t in r["tracks"]}
    assert set(tracks) == {"position", "quaternion", "morphTargetInfluences"}
    assert {t["name"].rsplit(".", 1)[0] for t in r["tracks"]} == {r["meshName"]}  # bound to our node
    for name, size in (("position", 3), ("quaternion", 4), ("morphTargetInfluences", info.n_targets)):
        t = tracks[name]
        assert t["keys"] == n, name  # one key per output frame
        assert t["valueSize"] == size, name
        assert t["maxKeyTimeError"] < 1e-5, name  # key k at k / fps


def test_three_mixer_vertices_match_animation(exported: dict[str, Any], three_report: dict[str, Any]) -> None:
    from fishmocap.render.gltf import glb_world_mapping

    model, anim = exported["model"], exported["anim"]
    s = 1e-3
    scale, offset = glb_world_mapping(tuple(anim.world_size), s)
    body = float(model.skeleton.body_len) * s  # metres
    errs = {}
    for k in three_report["frames"]:
        got = np.asarray(three_report["frameVertices"][str(k)], np.float64).reshape(-1, 3)
        v = np.asarray(anim.vertices[k], np.float64)
        want = np.zeros((len(v), 3))
        want[:, : v.shape[1]] = v
        want = want * scale + offset
        errs[k] = float(np.linalg.norm(got - want, axis=1).max()) / body
        # a neighbouring frame is much further away: the mixer really is at frame k
        j = k + 1 if k + 1 < len(anim.vertices) else k - 1
        nb = np.zeros_like(want)
        nb[:, : v.shape[1]] = anim.vertices[j]
        step = float(np.linalg.norm(got - (nb * scale + offset), axis=1).max()) / body
        assert step > 5 * errs[k], (k, j, step, errs[k])
    worst = max(errs.values())
    print(
        f"three.js vertex error, fraction of body length: {errs} (export measured "
        f"{exported['info'].max_error_fraction:.2e})"
    )
    assert worst < 1e-3, errs  # 0.1 % of the body length (export tolerance 0.05 %)
    # three.js reconstructs what export_glb measured (float32 round-off aside)
    assert worst <= exported["info"].max_error_fraction + 1e-5, errs


def test_three_webgl_render_matches_ours(
    exported: dict[str, Any], three_report: dict[str, Any], tmp_path: Path
) -> None:
    from PIL import Image

    from fishmocap.render.gl import Renderer

    model, anim = exported["model"], exported["anim"]
    gl = three_report["webgl"]
    if "unavailable" in gl:
        pytest.skip(f"no WebGL in this chromium: {gl['unavailable']}")
    assert gl["error"] == 0, gl
    w, h = RENDER_SIZE
    px = np.frombuffer(base64.b64decode(gl["pixels"]), np.uint8).reshape(h, w, 4)[::-1]  # top row first
    rgb = px[:, :, :3].astype(np.int16)
    covered = np.abs(rgb - 255).max(axis=2) > 24
    assert covered.sum() > 500, f"three.js drew almost nothing ({covered.sum()} px) on {gl['renderer']}"

    k = three_report["cfg"]["render"]["frame"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # CPU fallback without EGL is fine here
        r = Renderer(model, size=RENDER_SIZE, world_size=anim.world_size, background=(255, 255, 255))
        try:
            ours = r.render(anim.vertices[k])
        finally:
            r.close()
    ref = ours[:, :, :3].astype(np.int16)
    ref_cov = np.abs(ref - 255).max(axis=2) > 24
    iou = (covered & ref_cov).sum() / max(1, (covered | ref_cov).sum())
    both = covered | ref_cov
    colour = float(np.abs(rgb - ref)[both].mean())
    print(
        f"WebGL ({gl['renderer']}): {covered.sum()} px covered, ours {ref_cov.sum()}, "
        f"IoU {iou:.3f}, mean |ΔRGB| {colour:.2f} over the fish"
    )
    pair = tmp_path / "threejs_above_ours_below.png"
    Image.fromarray(np.concatenate([px[:, :, :3], ours[:, :, :3]], axis=0)).save(pair)
    assert iou > 0.95, f"coverage IoU {iou:.3f}, see {pair}"
    assert colour < 8, f"mean |dRGB| {colour:.2f} over the fish, see {pair}"
