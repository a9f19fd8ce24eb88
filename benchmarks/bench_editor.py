"""Editor latency: drag a control point → the re-deformed model on screen.

Builds a project from the synthetic fish (a ~3 k-vertex picture model), serves it, opens
the page in headless chromium and drags the left fin tip around. Each pointer move's
latency is measured in the page, from the input event's timestamp to:

* ``data``  — the server's vertices have arrived (POST /api/preview, JSON);
* ``drawn`` — the WebGL draw call with them has been issued;
* ``shown`` — the second animation frame after it has begun (the frame is on screen).

Also timed here: the server's own work per preview (``Project.preview``), the HTTP round
trip of a preview from Python, and the full re-retargeting after an edit is saved.
Target: ``shown`` < 100 ms for a 3 k-vertex model.

    python benchmarks/bench_editor.py [--moves 200] [--density 1.0] [--json out.json]
"""

from __future__ import annotations

import argparse
import http.client
import json
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


def build(root: Path, density: float) -> None:
    from PIL import Image

    from fishmocap.io.modelfile import save_model
    from fishmocap.io.motionfile import save_motion
    from fishmocap.synth import generate_fish_video, render_fish_picture
    from fishmocap.target.build import build_model

    root.mkdir(parents=True)
    sv = generate_fish_video(root / "fish.mp4", width=640, height=480, fps=25.0, seconds=4.0, seed=5)
    save_motion(sv.truth, root / "fish.motion.json")
    img, _ = render_fish_picture(size=384, seed=2)
    Image.fromarray(img).save(root.parent / "pic.png")
    save_model(build_model(root.parent / "pic.png", density=density), root / "pic.fishmodel")


def summary(xs: list[float]) -> dict[str, float]:
    a = np.asarray(xs)
    return {
        "n": int(a.size),
        "median": float(np.median(a)),
        "p95": float(np.percentile(a, 95)),
        "max": float(a.max()),
        "mean": float(a.mean()),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--moves", type=int, default=200, help="pointer moves to time (default 200)")
    ap.add_argument("--density", type=float, default=1.0, help="model mesh density (1.0 ≈ 3 k vertices)")
    ap.add_argument("--chromium", default="/usr/bin/chromium")
    ap.add_argument("--json", help="write the numbers here")
    a = ap.parse_args()

    from playwright.sync_api import sync_playwright

    from fishmocap.web.server import make_server

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "project"
        print("building the project …", flush=True)
        build(root, a.density)
        srv = make_server(root)
        threading.Thread(target=srv.serve_forever, daemon=True).start()
        proj = srv.project
        n_v = proj.models["pic"].n_vertices
        anim = proj.animation("pic")
        target = (anim.controls["l_fin"][anim.source_index.searchsorted(40)] + 5).tolist()

        t = []
        for _ in range(50):
            t0 = time.perf_counter()
            proj.preview("pic", 40, "l_fin", target, "model")
            t.append((time.perf_counter() - t0) * 1e3)
        server_ms = summary(t)
        conn = http.client.HTTPConnection(*srv.server_address[:2])
        body = json.dumps(
            {"model": "pic", "frame": 40, "point": "l_fin", "space": "model", "position": target}
        )
        t, size = [], 0
        for _ in range(50):
            t0 = time.perf_counter()
            conn.request(
                "POST",
                "/api/preview",
                body,
                {"Content-Type": "application/json", "X-Fishmocap-Token": srv.token},
            )
            size = len(conn.getresponse().read())
            t.append((time.perf_counter() - t0) * 1e3)
        http_ms = summary(t)
        proj.edits.add({"frame": 40, "point": "l_fin", "target": target, "space": "model", "span": 5})
        t0 = time.perf_counter()
        proj.animation("pic")
        recompute_ms = (time.perf_counter() - t0) * 1e3
        proj.edits.undo()

        with sync_playwright() as p:
            b = p.chromium.launch(executable_path=a.chromium, args=ARGS)
            pg = b.new_page(viewport={"width": 1400, "height": 900})
            pg.goto(srv.url)
            pg.wait_for_function("document.body.dataset.ready === '1'", timeout=60_000)
            backend = pg.evaluate("fishEditor.backend")
            pg.eval_on_selector("#scrub", "el => { el.value = 40; el.dispatchEvent(new Event('input')); }")
            pg.wait_for_function("(document.body.dataset.shown || '').startsWith('40:')")
            box = pg.locator("#model-handles circle[data-name='l_fin']").bounding_box()
            x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
            pg.mouse.move(x, y)
            pg.mouse.down()
            for k in range(a.moves):
                ang = 2 * np.pi * k / 50
                pg.mouse.move(x + 25 * np.sin(ang), y + 25 * (1 - np.cos(ang)))
                pg.wait_for_timeout(16)  # about one move per display frame, like a hand
            pg.wait_for_timeout(300)
            lat = pg.evaluate("fishEditor.latencies")
            pg.mouse.up()
            b.close()
        srv.shutdown()

    res = {
        "vertices": n_v,
        "backend": backend,
        "preview_json_bytes": size,
        "server_preview_ms": server_ms,
        "http_preview_ms": http_ms,
        "recompute_after_edit_ms": recompute_ms,
        "animation_frames": int(anim.n_frames),
        "browser_ms": {k: summary([r[k] for r in lat]) for k in ("data", "drawn", "shown")},
    }
    print(f"model: {n_v} vertices; page backend {backend}; preview reply {size / 1024:.0f} kB")
    print(
        f"server preview: median {server_ms['median']:.1f} ms; HTTP round trip median "
        f"{http_ms['median']:.1f} ms (p95 {http_ms['p95']:.1f})"
    )
    print(f"saved edit → whole animation ({anim.n_frames} frames) re-retargeted in {recompute_ms:.0f} ms")
    for k, s in res["browser_ms"].items():
        print(
            f"drag → {k:<5}: median {s['median']:6.1f} ms  p95 {s['p95']:6.1f}  "
            f"max {s['max']:6.1f}  (n={s['n']})"
        )
    shown = res["browser_ms"]["shown"]
    print(
        f"target < 100 ms drag → shown: median {'met' if shown['median'] < 100 else 'NOT met'}, "
        f"p95 {'met' if shown['p95'] < 100 else 'NOT met'}"
    )
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
