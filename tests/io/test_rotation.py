"""Videos tagged with a display rotation (a phone held upright) are read as displayed:
frames, sizes and so ``--select`` coordinates are the ones the user sees (issue 16)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

av = pytest.importorskip("av")


def _write_tagged(src: Path, dst: Path, degrees: int) -> None:
    """Re-encode ``src`` stored turned by -``degrees`` (counter-clockwise), with a display
    matrix saying to turn it back by ``degrees``: it displays exactly as ``src``."""
    from fishmocap.io.sources import open_source

    k = int(round(-degrees / 90)) % 4  # np.rot90 quarter turns that undo the display turn
    with open_source(src) as s:
        frames = [np.ascontiguousarray(np.rot90(f.image, k)) for f in s]
        fps = s.fps
    c = av.open(str(dst), "w")
    st = c.add_stream("libx264", rate=int(round(fps)))
    st.height, st.width = frames[0].shape[:2]
    st.pix_fmt = "yuv420p"
    st.options = {"crf": "12"}
    st.set_display_rotation(degrees)
    for img in frames:
        for p in st.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
            c.mux(p)
    for p in st.encode():
        c.mux(p)
    c.close()


@pytest.fixture(scope="module")
def clips(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from fishmocap.synth import generate_fish_video

    d = tmp_path_factory.mktemp("rot")
    generate_fish_video(d / "upright.mp4", width=320, height=192, fps=15.0, seconds=1.0, seed=8)
    out = {"upright": d / "upright.mp4"}
    for deg in (-90, 90, 180):
        out[str(deg)] = d / f"tagged{deg}.mp4"
        _write_tagged(out["upright"], out[str(deg)], deg)
    return out


@pytest.mark.parametrize("deg", ["-90", "90", "180"])
def test_frames_are_read_as_displayed(clips: dict[str, Path], deg: str) -> None:
    from fishmocap.io.sources import open_source

    with open_source(clips["upright"]) as a, open_source(clips[deg]) as b:
        assert (b.width, b.height) == (a.width, a.height) == (320, 192)
        fa, fb = next(iter(a)).image, next(iter(b)).image
        assert fb.shape == fa.shape
        assert np.abs(fa.astype(int) - fb.astype(int)).mean() < 4
        seeds = b.sample_frames(2)
        assert all(x.shape == fa.shape for x in seeds)


def test_capture_and_select_in_displayed_coordinates(clips: dict[str, Path]) -> None:
    from fishmocap.capture.pipeline import CaptureParams
    from fishmocap.io.videocapture import capture_video

    upright = capture_video(clips["upright"], CaptureParams(), progress=False)
    first = upright.tracked_frames[0]
    select = tuple(first.pose.center)  # a point on the fish, as the user sees it
    tagged = capture_video(clips["-90"], CaptureParams(select=select), progress=False)
    assert (tagged.source.width, tagged.source.height) == (320, 192)
    assert len(tagged.tracked_frames) >= len(upright.tracked_frames) - 1
    by_index = {f.index: f for f in upright.tracked_frames}
    d = [
        np.hypot(*(f.pose.center - by_index[f.index].pose.center))
        for f in tagged.tracked_frames
        if f.index in by_index
    ]
    assert np.median(d) < 1.5, np.median(d)
