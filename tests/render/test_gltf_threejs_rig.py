"""three.js plays the rig layout (issue 14): skeleton, skin and corrective shape keys.

The same file as test_gltf_rig.py's Blender check (the cartoon fish on a 1 s analytic swim,
keys at the source's 30 fps), loaded with three.js's GLTFLoader in headless chromium
(harness of test_gltf_threejs.py); the mixer's CPU-skinned vertices at keys must match
the MLS result within 1 % of the body length and the file's own reported error.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from tests.render.test_gltf_rig import rigged  # noqa: F401  (the module fixture)
from tests.render.test_gltf_threejs import _chromium, page_config, run_page, serve_page

pytestmark = [pytest.mark.browser, pytest.mark.slow]


@pytest.fixture(scope="module")
def rig_report(rigged: dict[str, Any]) -> dict[str, Any]:  # noqa: F811
    pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    exe = _chromium()
    if exe is None:
        pytest.skip("chromium not found (apt-get install chromium, or set FISHMOCAP_CHROMIUM)")
    info = rigged["info"]
    cfg = page_config(rigged["anim"], [30, 0, 7, 15, 23], 15)
    cfg["fps"] = info.fps  # keys at the source's rate, not the animation's output rate
    with serve_page(rigged["path"]) as url:
        return run_page(exe, url, cfg, timeout_ms=30_000)


def test_three_plays_the_rig(rigged: dict[str, Any], rig_report: dict[str, Any]) -> None:  # noqa: F811
    from fishmocap.render.gltf import glb_world_mapping

    model, anim, info = rigged["model"], rigged["anim"], rigged["info"]
    r = rig_report
    assert r["meshes"] == 1 and r["vertexCount"] == model.n_vertices
    assert r["morphTargets"] == info.n_targets
    scale, offset = glb_world_mapping(tuple(anim.world_size), 1e-3)
    body = float(model.skeleton.body_len) * 1e-3
    errs = {}
    for k in (30, 0, 7, 15, 23):
        got = np.asarray(r["frameVertices"][str(k)], np.float64).reshape(-1, 3)
        want = np.zeros((model.n_vertices, 3))
        want[:, :2] = anim.vertices[6 * k]
        errs[k] = float(np.linalg.norm(got - (want * scale + offset), axis=1).max()) / body
    print(f"three.js rig vertex error (fraction of BL) {errs}")
    assert max(errs.values()) < 0.01, errs
    assert max(errs.values()) <= info.max_error_fraction + 1e-4, errs
