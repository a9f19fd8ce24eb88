"""The Tk window under a virtual X server: keys and a click reach the loop.

Skipped unless ``Xvfb`` and ``xdotool`` are installed (``apt-get install xvfb xdotool``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time

import pytest

from .support import decode_count

pytestmark = pytest.mark.skipif(
    not (shutil.which("Xvfb") and shutil.which("xdotool")), reason="needs Xvfb and xdotool"
)

SCRIPT = """
import sys
from fishmocap.live.loop import run_live
run_live(sys.argv[1], model=sys.argv[2], record=sys.argv[3], stats_path=sys.argv[4])
"""


@pytest.fixture
def display():
    xvfb = subprocess.Popen(["Xvfb", "-displayfd", "1", "-screen", "0", "1280x800x24", "-nolisten",
                             "tcp"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        line = xvfb.stdout.readline().strip()  # the display number, once it is ready
        if not line.isdigit():
            pytest.skip("Xvfb did not start")
        yield f":{line}"
    finally:
        xvfb.terminate()
        xvfb.wait(timeout=10)


@pytest.fixture(scope="module")
def window_clip(tmp_path_factory):
    """A 12 s 320x192 clip: the window plays it in real time, and the keys below take
    about 9 s on a loaded machine (the run must still be going when ``q`` arrives)."""
    from fishmocap.synth import generate_fish_video

    path = tmp_path_factory.mktemp("live-window") / "window.mp4"
    generate_fish_video(path, width=320, height=192, fps=30, seconds=12.0, seed=4, supersample=1)
    return path


def _xdo(env, *args):
    return subprocess.run(["xdotool", *args], env=env, capture_output=True, text=True, timeout=10)


def test_window_keys_and_click(display, window_clip, model_file, tmp_path):
    env = dict(os.environ, DISPLAY=display)
    rec, st = tmp_path / "rec.mp4", tmp_path / "stats.json"
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT, str(window_clip), str(model_file),
                             str(rec), str(st)], env=env, stderr=subprocess.PIPE, text=True)
    try:
        wid = ""
        for _ in range(120):
            wid = _xdo(env, "search", "--name", "fishmocap live").stdout.split("\n")[0].strip()
            if wid or proc.poll() is not None:
                break
            time.sleep(0.25)
        assert wid, "the live window did not appear"
        time.sleep(4.0)  # the first frames are shown (a cold numba cache compiles first)
        _xdo(env, "mousemove", "--window", wid, "160", "96")
        _xdo(env, "click", "1")  # on the source panel: select there
        time.sleep(1.0)
        _xdo(env, "windowfocus", "--sync", wid)
        for key, wait in (("s", 0.6), ("s", 0.6), ("space", 2.0), ("space", 0.6)):
            _xdo(env, "key", key)  # stop, restart recording; pause (frames skip), resume
            time.sleep(wait)
        _xdo(env, "key", "q")
        rc = proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert rc == 0, proc.stderr.read()
    d = json.loads(st.read_text())
    assert d["ended_by"] == "stopped", d["ended_by"]  # q, before the 12 s clip ended
    assert d["reselections"] >= 1, "the click did not reach the loop"
    assert d["frames_paused"] >= 1, "space (pause) did not reach the loop"
    rec2 = tmp_path / "rec-2.mp4"
    assert [r["path"] for r in d["recordings"]] == [str(rec), str(rec2)]
    for r in d["recordings"]:
        assert decode_count(r["path"])[0] == r["frames"] >= 1
