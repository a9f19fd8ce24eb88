"""Frame writers: round trips per format, atomicity, clear errors."""

from __future__ import annotations

import os

import av
import numpy as np
import pytest
from PIL import Image

from fishmocap.render.writers import WriterError, known_formats, open_writer

W, H = 64, 48


def frames(n: int, *, alpha: bool = False) -> list[np.ndarray]:
    """Smooth frames (codec-friendly) that differ from one another: a moving square."""
    out = []
    yy, xx = np.mgrid[:H, :W]
    for k in range(n):
        f = np.zeros((H, W, 4 if alpha else 3), np.uint8)
        f[..., 0] = xx * 4
        f[..., 1] = yy * 5
        f[8:24, 4 + 3 * k : 20 + 3 * k, 2] = 250
        if alpha:
            f[..., 3] = 0
            f[4:44, 8:56, 3] = 255
        out.append(f)
    return out


def _decode_mp4(path) -> tuple[list[np.ndarray], float]:
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        rate = float(s.average_rate)
        return [f.to_ndarray(format="rgb24") for f in c.decode(video=0)], rate


def test_mp4_round_trip(tmp_path) -> None:
    src = frames(12)
    with open_writer(tmp_path / "a.mp4", fps=25, size=(W, H)) as w:
        for f in src:
            w.write(f)
        assert w.frame_count == 12
    out, rate = _decode_mp4(tmp_path / "a.mp4")
    assert len(out) == 12 and rate == pytest.approx(25)
    assert out[0].shape == (H, W, 3)
    for a, b in zip(out, src, strict=True):
        assert np.abs(a.astype(int) - b).mean() < 4
    with av.open(str(tmp_path / "a.mp4")) as c:
        assert c.streams.video[0].codec_context.name in ("h264", "mpeg4")
    assert [p.name for p in tmp_path.iterdir()] == ["a.mp4"]  # no temp file left


def test_mp4_odd_size_is_padded_and_rgba_goes_over_black(tmp_path) -> None:
    f = np.zeros((31, 45, 4), np.uint8)
    f[..., 1] = 200
    f[:, 20:, 3] = 255
    with open_writer(tmp_path / "odd.mp4", fps=30, size=(45, 31)) as w:
        for _ in range(3):
            w.write(f)
    out, _ = _decode_mp4(tmp_path / "odd.mp4")
    assert out[0].shape == (32, 46, 3)
    assert out[1][15, 5, 1] < 20  # transparent → black
    assert abs(int(out[1][15, 35, 1]) - 200) < 8


def test_gif_keeps_transparency(tmp_path) -> None:
    src = frames(5, alpha=True)
    with open_writer(tmp_path / "a.gif", fps=20, size=(W, H)) as w:
        for f in src:
            w.write(f)
    im = Image.open(tmp_path / "a.gif")
    assert im.n_frames == 5 and im.info.get("loop") == 0
    assert im.info.get("duration") == 50
    im.seek(2)
    rgba = np.asarray(im.convert("RGBA")).astype(int)
    assert rgba[0, 0, 3] == 0 and rgba[20, 30, 3] == 255
    opaque = src[2][..., 3] == 255
    assert np.abs(rgba[..., :3] - src[2][..., :3])[opaque].mean() < 6


def test_gif_opaque_frames_and_frame_timing(tmp_path) -> None:
    with open_writer(tmp_path / "b.gif", fps=30, size=(W, H)) as w:
        for f in frames(6):
            w.write(f)
    im = Image.open(tmp_path / "b.gif")
    durations = []
    for i in range(im.n_frames):
        im.seek(i)
        durations.append(im.info["duration"])
    # GIF counts in 10 ms: 30 fps → 30/30/40 ms … keeps 0.2 s for 6 frames
    assert im.n_frames == 6 and sum(durations) == 200
    assert "transparency" not in im.info


def test_webp_keeps_alpha(tmp_path) -> None:
    src = frames(4, alpha=True)
    with open_writer(tmp_path / "a.webp", fps=10, size=(W, H)) as w:
        for f in src:
            w.write(f)
    im = Image.open(tmp_path / "a.webp")
    assert im.n_frames == 4 and im.mode == "RGBA"
    im.seek(3)
    rgba = np.asarray(im.convert("RGBA")).astype(int)
    assert rgba[0, 0, 3] == 0 and rgba[20, 30, 3] == 255
    opaque = src[3][..., 3] == 255
    assert np.abs(rgba[..., :3] - src[3][..., :3])[opaque].mean() < 8


def test_png_folder_appears_only_on_close(tmp_path) -> None:
    src = frames(3, alpha=True)
    target = tmp_path / "seq"
    w = open_writer(target, fps=30, size=(W, H))
    for f in src:
        w.write(f)
    assert not target.exists()
    w.close()
    names = sorted(os.listdir(target))
    assert names == ["frame_00000.png", "frame_00001.png", "frame_00002.png"]
    np.testing.assert_array_equal(np.asarray(Image.open(target / names[1])), src[1])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["seq"]


def test_png_pattern_into_an_existing_folder(tmp_path) -> None:
    keep = tmp_path / "notes.txt"
    keep.write_text("mine")
    src = frames(2)
    with open_writer(tmp_path / "shot_%03d.png", fps=30, size=(W, H)) as w:
        for f in src:
            w.write(f)
        assert not (tmp_path / "shot_000.png").exists()
    np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "shot_001.png")), src[1])
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "notes.txt",
        "shot_000.png",
        "shot_001.png",
    ]
    assert keep.read_text() == "mine"


@pytest.mark.parametrize("name", ["a.mp4", "a.gif", "a.webp", "seq", "p_%04d.png"])
def test_exception_aborts_and_leaves_an_existing_output_untouched(tmp_path, name: str) -> None:
    target = tmp_path / name
    if "%" not in name and "." in name:
        target.write_bytes(b"old")
    with pytest.raises(RuntimeError, match="boom"):
        with open_writer(target, fps=30, size=(W, H)) as w:
            w.write(frames(1)[0])
            raise RuntimeError("boom")
    left = sorted(p.name for p in tmp_path.iterdir())
    if "%" in name or "." not in name:
        assert left == []
    else:
        assert left == [name] and target.read_bytes() == b"old"


def test_a_bad_frame_aborts_inside_with(tmp_path) -> None:
    target = tmp_path / "a.mp4"
    with pytest.raises(WriterError, match="expected size 64x48, got 10x10"):
        with open_writer(target, fps=30, size=(W, H)) as w:
            w.write(frames(1)[0])
            w.write(np.zeros((10, 10, 3), np.uint8))
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(WriterError, match="uint8"):
        with open_writer(target, fps=30, size=(W, H)) as w:
            w.write(np.zeros((H, W, 3), np.float32))
    assert list(tmp_path.iterdir()) == []


def test_close_without_frames_writes_nothing(tmp_path) -> None:
    w = open_writer(tmp_path / "a.gif", fps=30, size=(W, H))
    with pytest.raises(WriterError, match="no frames"):
        w.close()
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(WriterError, match="closed"):
        w.write(frames(1)[0])


def test_a_forgotten_writer_cleans_up(tmp_path) -> None:
    import gc

    w = open_writer(tmp_path / "a.mp4", fps=30, size=(W, H))
    w.write(frames(1)[0])
    assert len(list(tmp_path.iterdir())) == 1  # the temporary file
    del w
    gc.collect()
    assert list(tmp_path.iterdir()) == []


def test_clear_errors(tmp_path) -> None:
    with pytest.raises(WriterError, match=r"unknown output format '\.avi'.*\.gif.*\.mp4.*\.webp"):
        open_writer(tmp_path / "a.avi", fps=30, size=(W, H))
    with pytest.raises(WriterError, match="output folder does not exist"):
        open_writer(tmp_path / "missing" / "a.mp4", fps=30, size=(W, H))
    with pytest.raises(WriterError, match="output folder does not exist"):
        open_writer(tmp_path / "missing" / "f_%03d.png", fps=30, size=(W, H))
    with pytest.raises(WriterError, match="fps"):
        open_writer(tmp_path / "a.mp4", fps=0, size=(W, H))
    with pytest.raises(WriterError, match="size"):
        open_writer(tmp_path / "a.mp4", fps=30, size=(0, H))
    with pytest.raises(WriterError, match="pattern"):
        open_writer(tmp_path / "f_%d_%d.png", fps=30, size=(W, H))
    assert {".mp4", ".gif", ".webp"} <= set(known_formats())
    assert list(tmp_path.iterdir()) == []


def test_mp4_keeps_colours_bt601_limited_range(tmp_path) -> None:
    # the RGB → YUV 4:2:0 conversion is ours (OpenCV) and must match what decoders
    # assume (BT.601, limited range, swscale's default): saturated patches come back
    cols = [(255, 0, 0), (0, 255, 0), (0, 0, 255), (255, 255, 0), (0, 255, 255), (255, 0, 255),
            (255, 255, 255), (0, 0, 0), (128, 128, 128), (200, 120, 40), (30, 60, 200),
            (250, 200, 180)]  # fmt: skip
    f = np.zeros((64, 96, 3), np.uint8)
    for i, c in enumerate(cols):
        y, x = divmod(i, 4)
        f[y * 21 : (y + 1) * 21, x * 24 : (x + 1) * 24] = c
    with open_writer(tmp_path / "c.mp4", fps=30, size=(96, 64)) as w:
        for _ in range(4):
            w.write(f)
    out, _ = _decode_mp4(tmp_path / "c.mp4")
    for i, c in enumerate(cols):
        y, x = divmod(i, 4)
        patch = out[2][y * 21 + 5 : (y + 1) * 21 - 5, x * 24 + 5 : (x + 1) * 24 - 5]
        np.testing.assert_allclose(patch.reshape(-1, 3).mean(axis=0), c, atol=3)


def test_background_writer_encodes_in_order_and_reports_errors(tmp_path) -> None:
    from fishmocap.render.animate import _BackgroundWriter

    src = frames(10)
    with open_writer(tmp_path / "a.mp4", fps=25, size=(W, H)) as w, _BackgroundWriter(w) as bw:
        for f in src:
            bw.write(f)
    out, _ = _decode_mp4(tmp_path / "a.mp4")
    assert len(out) == 10
    for a, b in zip(out, src, strict=True):
        assert np.abs(a.astype(int) - b).mean() < 4
    # a bad frame fails in the worker; the error reaches the producer, nothing is written
    with pytest.raises(WriterError, match="size"):
        with open_writer(tmp_path / "b.mp4", fps=25, size=(W, H)) as w:
            with _BackgroundWriter(w) as bw:
                bw.write(np.zeros((H + 2, W, 3), np.uint8))
                for f in src:
                    bw.write(f)
    assert not (tmp_path / "b.mp4").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.mp4"]
