"""The editor in a real browser (Debian's chromium via playwright, headless).

Skipped, with the reason, when playwright or chromium is missing. Everything runs on
loopback; the page loads nothing from the network.
"""

from __future__ import annotations

import base64
import io
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.web.conftest import VIDEO

pytestmark = [pytest.mark.browser, pytest.mark.slow]

CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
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


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    exe = _chromium()
    if exe is None:
        pytest.skip("chromium not found (apt-get install chromium, or set FISHMOCAP_CHROMIUM)")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture
def page(browser: Any) -> Iterator[Any]:
    # playwright's wait_for_function evaluates its predicate with eval, which the editor's
    # CSP forbids; test_page_works_under_its_csp checks the page with the CSP enforced
    ctx = browser.new_context(viewport={"width": 1280, "height": 860}, bypass_csp=True)
    pg = ctx.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    # the page must work offline: refuse anything that is not our own loopback server
    pg.route(re.compile(r"^(?!http://127\.0\.0\.1:).*"), lambda route: route.abort())
    pg.errors = errors
    yield pg
    ctx.close()
    assert errors == [], errors


def open_editor(page: Any, url: str) -> None:
    page.goto(url)
    page.wait_for_function("document.body.dataset.ready === '1'", timeout=30_000)


def scrub_to(page: Any, frame: int) -> None:
    page.eval_on_selector(
        "#scrub", "(el, f) => { el.value = f; el.dispatchEvent(new Event('input')); }", frame
    )
    page.wait_for_function(
        "f => (document.body.dataset.shown || '').startsWith(f + ':')", arg=frame, timeout=20_000
    )


def canvas_pixels(page: Any) -> np.ndarray:
    from PIL import Image

    url = page.eval_on_selector("#model-canvas", "c => c.toDataURL('image/png')")
    return np.asarray(Image.open(io.BytesIO(base64.b64decode(url.split(",", 1)[1]))).convert("RGB"))


def drag_handle(page: Any, view: str, name: str, dx: float, dy: float, steps: int = 8) -> None:
    h = page.locator(f"#{view}-handles circle[data-name='{name}']")
    box = h.bounding_box()
    assert box is not None, f"no {name} handle in the {view} view"
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    for k in range(1, steps + 1):
        page.mouse.move(x + dx * k / steps, y + dy * k / steps)
        page.wait_for_timeout(15)
    page.mouse.up()


def wait_edits(page: Any, n: int) -> None:
    page.wait_for_function("n => fishEditor.edits.length === n && !fishEditor.drag", arg=n, timeout=20_000)
    page.wait_for_function(
        "() => (document.body.dataset.shown || '').endsWith(':' + fishEditor.editsVersion)", timeout=20_000
    )


def decode(path_or_bytes: Any) -> list[np.ndarray]:
    import av

    src = io.BytesIO(path_or_bytes) if isinstance(path_or_bytes, bytes) else str(path_or_bytes)
    with av.open(src) as c:
        return [f.to_ndarray(format="rgb24").astype(np.int16) for f in c.decode(video=0)]


def decode_gif(path: Path) -> list[np.ndarray]:
    from PIL import Image, ImageSequence

    with Image.open(path) as im:
        return [np.asarray(f.convert("RGB"), dtype=np.int16) for f in ImageSequence.Iterator(im)]


def test_scrub_drag_reload_export(page: Any, server: Any, project_dir: Path) -> None:
    open_editor(page, server.url)
    assert page.evaluate("fishEditor.backend") in ("webgl", "canvas2d")
    assert page.locator("#plots path.curve").count() == 3  # tail angle, heading, speed
    scrub_to(page, 12)
    assert page.get_attribute("#source-image", "href").startswith("/api/frame/12.jpg")
    before_px = canvas_pixels(page)
    before_v = np.array(page.evaluate("fishEditor.verts"))
    span = page.evaluate("fishEditor.span")
    drag_handle(page, "model", "l_fin", 30, 24)
    wait_edits(page, 1)
    after_v = np.array(page.evaluate("fishEditor.verts"))
    after_px = canvas_pixels(page)
    moved = np.abs(after_v - before_v).reshape(-1, 2).max(axis=1)
    assert moved.max() > 3.0  # the fin follows the drag …
    assert np.median(moved) < 0.5  # … and the far side of the body stays put
    assert (np.abs(after_px.astype(int) - before_px).max(axis=2) > 40).sum() > 30
    edit = page.evaluate("fishEditor.edits[0]")
    assert edit["point"] == "l_fin" and edit["frame"] == 12 and edit["space"] == "model"
    assert edit["span"] == span
    assert page.locator("#edits tbody tr").count() == 1

    page.reload()
    open_editor(page, server.url)
    assert page.evaluate("fishEditor.frame") == 12  # the session came back
    page.wait_for_function("(document.body.dataset.shown || '').startsWith('12:')")
    assert page.locator("#edits tbody tr").count() == 1
    assert "keyed" in page.get_attribute("#model-handles circle[data-name='l_fin']", "class")
    assert np.allclose(page.evaluate("fishEditor.verts"), after_v, atol=1e-6)
    assert not page.is_disabled("#undo")

    exported = {}
    for fmt in ("mp4", "gif", "json"):
        page.click(f"button.export[data-format='{fmt}']")
        page.wait_for_function(
            "f => (document.querySelector('#exports a') || {}).textContent === 'carp.' + f",
            arg=fmt,
            timeout=120_000,
        )
        exported[fmt] = project_dir / "exports" / f"carp.{fmt}"
        plain = project_dir / f"plain.{fmt}"  # the unedited animation, from `fishmocap retarget`
        subprocess.run(
            [
                sys.executable,
                "-m",
                "fishmocap",
                "retarget",
                str(project_dir / "fish.motion.json"),
                str(project_dir / "carp.fishmodel"),
                "-o",
                str(plain),
                "--upright",
                "rotate",  # the editor shows, edits and exports the rotated picture
                "--angles",
                "absolute",  # and retargets with the paper's angles, in the tank's frame
                "--fit",
                "none",
                "--no-progress",
            ],
            check=True,
            timeout=120,
            capture_output=True,
        )
    ours = json.loads(exported["json"].read_text())["frames"]
    theirs = json.loads((project_dir / "plain.json").read_text())["frames"]
    n_out = 29 * 6 + 1
    assert len(ours) == len(theirs) == n_out
    in_span = np.array([abs(f["source_index"] - 12) < span for f in ours])
    # control points: exactly the output frames within the span changed, the rest are identical
    differs = np.array([a != b for a, b in zip(ours, theirs, strict=True)])
    assert np.array_equal(differs, in_span)

    # videos play at the source's speed (GIF 50 fps, MP4 60 fps, resampled from the 90 fps
    # animation): video frame k shows source frame k * 15 / rate; resampled frames blend
    # two output frames, so the span is one output frame wider there
    def video_span(n: int, rate: float) -> tuple[np.ndarray, int]:
        src = ours[0]["source_index"] + np.arange(n) * VIDEO["fps"] / rate
        return np.abs(src - 12) < span + 1.0 / 6, int(np.argmin(np.abs(src - 12)))

    # GIF (lossless once quantised): changed pictures only within the span, clearly at the key
    gif_e, gif_p = decode_gif(exported["gif"]), decode_gif(project_dir / "plain.gif")
    assert len(gif_e) == len(gif_p) >= 90  # 2 s at 50 fps (Pillow merges the held last frames)
    changed = np.array([(np.abs(a - b).max(axis=2) > 0).sum() for a, b in zip(gif_e, gif_p, strict=True)])
    gif_span, gif_key = video_span(len(gif_e), 50.0)
    assert changed[gif_key] > 100
    assert changed[~gif_span].max() == 0
    # MP4 is lossy: x264's look-ahead and P-frames spread a little codec noise around a
    # changed stretch, so only check that the difference peaks within the span and that
    # frames well before it (beyond the look-ahead) are bit-identical
    mp4_e, mp4_p = decode(exported["mp4"]), decode(project_dir / "plain.mp4")
    assert len(mp4_e) == len(mp4_p) == 120  # 2 s at 60 fps
    sad = np.array([np.abs(a - b).sum() for a, b in zip(mp4_e, mp4_p, strict=True)])
    mp4_span, _ = video_span(len(mp4_e), 60.0)
    in_span = mp4_span
    assert in_span[int(np.argmax(sad))]
    assert sad[: max(0, int(np.flatnonzero(in_span)[0]) - 40)].max(initial=0) == 0


def test_fix_a_captured_point_undo_redo_delete(page: Any, server: Any) -> None:
    open_editor(page, server.url)
    scrub_to(page, 6)
    before = page.evaluate("fishEditor.motion.frames[6].points.tail")
    v0 = np.array(page.evaluate("fishEditor.verts"))
    drag_handle(page, "source", "tail", 0, 18)
    wait_edits(page, 1)
    page.wait_for_function("fishEditor.motion.frames[6].points.tail[1] > %f" % (before[1] + 3))
    assert page.evaluate("fishEditor.edits[0].space") == "capture"
    v1 = np.array(page.evaluate("fishEditor.verts"))
    assert np.abs(v1 - v0).max() > 1.0  # the model followed the fixed capture
    page.click("#undo")
    wait_edits(page, 0)
    assert np.allclose(page.evaluate("fishEditor.verts"), v0, atol=1e-6)
    page.click("#redo")
    wait_edits(page, 1)
    page.click("#edits tbody button.delete")
    wait_edits(page, 0)
    assert page.locator("#edits tbody tr").count() == 0


def test_playback_advances_frames(page: Any, server: Any) -> None:
    open_editor(page, server.url)
    scrub_to(page, 0)
    page.click("#play")
    page.wait_for_function("fishEditor.frame >= 5", timeout=20_000)
    page.click("#play")
    f = page.evaluate("fishEditor.frame")
    page.wait_for_timeout(300)
    assert page.evaluate("fishEditor.frame") == f  # paused


def _start_server(project: Path, port: int = 0) -> tuple[subprocess.Popen[str], str]:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "fishmocap.web.server", str(project), str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
    )
    assert proc.stdout is not None
    deadline = time.monotonic() + 60
    lines: list[str] = []
    result: list[str] = []

    def read() -> None:
        for line in proc.stdout:  # type: ignore[union-attr]
            lines.append(line)
            m = re.search(r"(http://127\.0\.0\.1:\d+/\S*)", line)
            if m:
                result.append(m.group(1))
                return

    t = threading.Thread(target=read, daemon=True)
    t.start()
    t.join(max(0.0, deadline - time.monotonic()))
    if not result:
        proc.kill()
        pytest.fail(f"editor server did not start: {''.join(lines)}")
    return proc, result[0]


def test_kill_9_loses_no_saved_edit(page: Any, project_dir: Path) -> None:
    proc, url = _start_server(project_dir)
    try:
        open_editor(page, url)
        scrub_to(page, 8)
        drag_handle(page, "model", "r_fin", -20, 25)
        wait_edits(page, 1)
        scrub_to(page, 20)
        drag_handle(page, "model", "tail", 20, -15)
        wait_edits(page, 2)
        saved = page.evaluate("fishEditor.edits.map(e => [e.frame, e.point, e.target])")
        page.evaluate(
            "fetch('/api/session', {method: 'PUT', headers: {'Content-Type': 'application/json'}, "
            "body: JSON.stringify({frame: 20})})"
        )
        page.wait_for_timeout(400)
    finally:
        os.kill(proc.pid, signal.SIGKILL)  # no shutdown handler runs
        proc.wait(10)
    assert json.loads((project_dir / "edits.json").read_text())["format"] == "fishmocap.edits"
    from urllib.parse import urlsplit

    port = int(urlsplit(url).port or 0)
    proc2, url2 = _start_server(project_dir, port)
    try:
        open_editor(page, url2)
        again = page.evaluate("fishEditor.edits.map(e => [e.frame, e.point, e.target])")
        assert again == saved
        assert page.evaluate("fishEditor.frame") == 20
        assert not page.is_disabled("#undo")  # the undo history survived as well
        page.click("#undo")
        wait_edits(page, 1)
    finally:
        proc2.terminate()
        proc2.wait(10)


def test_page_works_under_its_csp(browser: Any, server: Any) -> None:
    """The page loads, draws and edits with the CSP enforced (no inline script or eval),
    through the token URL → cookie → redirect; without the token it gets a 403."""
    ctx = browser.new_context(viewport={"width": 1280, "height": 860})
    pg = ctx.new_page()
    problems: list[str] = []
    pg.on("pageerror", lambda e: problems.append(str(e)))
    pg.on("console", lambda m: problems.append(m.text) if m.type == "error" else None)
    try:
        resp = pg.goto(server.base_url)
        assert resp is not None and resp.status == 403
        problems.clear()  # the 403 itself is logged as a console error
        pg.goto(server.url)
        assert pg.url == server.base_url  # the token left the address bar for a cookie
        deadline = time.monotonic() + 30
        while pg.evaluate("document.body.dataset.ready") != "1":
            assert time.monotonic() < deadline, problems
            time.sleep(0.1)
        n = pg.evaluate("fishEditor.edits.length")
        st = pg.evaluate(
            """async () => (await fetch('/api/edits', {method: 'POST',
                 headers: {'Content-Type': 'application/json'},
                 body: JSON.stringify({frame: 4, point: 'head', target: [100, 90], span: 1})})).status"""
        )
        assert st == 201 and n == 0
        assert problems == [], problems
    finally:
        ctx.close()
