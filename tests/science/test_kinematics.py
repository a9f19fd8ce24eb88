"""Kinematics against what the generator knows: its tail-beat and fin-beat frequencies
(set exactly with ``tail_beat_hz=(f, f)``, ``fin_hz=(g, g)``) and the tail tip's lateral
excursion from its own swimming path; plus analytic bends, gaps, units and the report."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from fishmocap.errors import MissingDependencyError
from fishmocap.motion import Motion, MotionFrame, SourceInfo
from fishmocap.science.kinematics import KinematicsParams, compute_kinematics
from fishmocap.science.truth import fundamental_amplitude, generator_swim
from fishmocap.synth import SwimParams, render_fish_picture

FPS = 30.0
STRAIGHT = SwimParams(tail_beat_hz=(3.3, 3.3), fin_hz=(1.3, 1.3), speed_variation=0.0, turn_rate=0.0)
TURNS = SwimParams(tail_beat_hz=(2.7, 2.7), fin_hz=(1.1, 1.1), speed_variation=0.0, turn_rate=1.5)


def _swim(seed: int, params: SwimParams, seconds: float = 6.0):  # type: ignore[no-untyped-def]
    # A big empty frame: no wall ever makes the generator slow down or turn back.
    return generator_swim(
        seed=seed, seconds=seconds, fps=FPS, width=4000, height=4000, body_length=100, swim_params=params
    )


def _truth_amplitudes(g, kin, freq: float) -> np.ndarray:  # type: ignore[no-untyped-def]
    t = np.arange(len(g.tail_lateral)) / FPS
    return np.array(
        [
            fundamental_amplitude(t, g.tail_lateral, s, e, freq)
            for s, e in zip(kin.beats["start"], kin.beats["end"], strict=True)
        ]
    )


@pytest.mark.parametrize(("params", "seed"), [(STRAIGHT, 0), (STRAIGHT, 1), (TURNS, 0), (TURNS, 1)])
def test_tail_beats_match_the_generator(params: SwimParams, seed: int) -> None:
    g = _swim(seed, params)
    kin = compute_kinematics(g.truth)
    f_true = params.tail_beat_hz[0]
    assert kin.n_beats >= 14  # 6 s at 2.7-3.3 Hz, none lost
    # The targets are 2 % and 5 %; on exact poses the kinematics do much better, and
    # these tighter bounds catch a regression (e.g. whole-frame peak times: 1 %).
    f = float(np.median(kin.beats["frequency"]))
    assert abs(f - f_true) / f_true < 0.005
    amp = kin.beats["tail_amplitude"]
    truth = _truth_amplitudes(g, kin, f_true)
    assert np.all(truth > 0.03 * g.body_length)  # a real oscillation, not noise
    assert abs(float(np.median(amp / truth)) - 1.0) < 0.03
    # The fins beat at the generator's frequency too.
    g_true = params.fin_hz[0]
    assert np.all(np.abs(kin.fin_beat_frequency - g_true) / g_true < 0.05)
    # Units: px and s, body length BL, a continuous swim.
    assert kin.unit == "px"
    assert abs(kin.body_length - g.body_length) / g.body_length < 0.01
    assert [b["kind"] for b in kin.bouts] == ["swim"]
    assert abs(np.nanmedian(kin.path_speed) / g.body_length - params.speed) < 0.1 * params.speed
    if params is STRAIGHT:
        assert np.nanmedian(np.abs(kin.turning_rate)) < 5.0  # head yaw is not a turn


def test_amplitude_grows_toward_the_tail() -> None:
    kin = compute_kinematics(_swim(2, STRAIGHT, seconds=4.0).truth)
    env = np.nanmedian(kin.beats["body_amplitude"], axis=0)
    # The generator's wave amplitude grows toward the tail; the head recoils a little:
    # the swaying is least in the front half (the "pivot"), greatest at the tail.
    back = kin.arc > 0.6
    assert np.all(np.diff(env[back]) > -0.05 * env[-1])
    assert 0.1 < kin.arc[int(np.argmin(env))] < 0.5
    assert env[-1] > 1.6 * env.min() and int(np.argmax(env)) >= len(env) - 3


@pytest.mark.parametrize("bend", [-2.0, 1.5])
def test_sign_and_size_of_a_uniform_bend(bend: float) -> None:
    # A fish bent into an arc of curvature bend/BL, positive toward its left.
    _, pose = render_fish_picture(size=512, seed=3, bend=bend, angle=30.0)
    frames = [MotionFrame(index=i, time=i / FPS, pose=pose) for i in range(10)]
    motion = Motion(
        source=SourceInfo("<arc>", 512, 512, FPS, 10), params={"u_num": 3, "l_num": 15}, frames=frames
    )
    kin = compute_kinematics(motion)
    c = np.nanmedian(kin.curvature * kin.body_length, axis=0)
    assert np.all(np.sign(c) == np.sign(bend))
    assert abs(float(np.median(c)) - bend) < 0.1 * abs(bend)
    assert np.sign(np.nanmedian(kin.tail_angle)) == np.sign(bend)
    # The snout points at +30° (image coords); the centre → head chord of an arc of
    # curvature k over the arc length s_c turns from it by k s_c / 2.
    s_c = kin.arc[4]  # the centre, after the head and 3 up_axis samples
    assert abs(np.nanmedian(kin.heading) - (30.0 + np.degrees(bend * s_c / 2))) < 1.0
    assert kin.n_beats == 0
    assert np.allclose(np.nan_to_num(kin.speed), 0.0, atol=1e-6)


def test_gaps_and_low_confidence() -> None:
    g = _swim(4, STRAIGHT, seconds=5.0)
    frames = list(g.truth.frames)
    short = range(40, 42)  # 2 frames: interpolated
    long_ = range(80, 110)  # 1 s: left NaN, splits the beats
    for i in short:
        frames[i] = MotionFrame(index=i, time=frames[i].time, pose=None)
    for i in long_:
        # Low-confidence frames are treated as untracked.
        frames[i] = replace(frames[i], confidence=0.2) if i % 2 else MotionFrame(i, frames[i].time, None)
    motion = Motion(source=g.truth.source, params=g.truth.params, frames=frames)
    kin = compute_kinematics(motion)
    assert kin.interpolated[list(short)].all() and np.isfinite(kin.tail_angle[list(short)]).all()
    assert not kin.valid[list(long_)].any()
    for a in (kin.speed, kin.tail_angle, kin.curvature, kin.lateral, kin.path_speed):
        assert np.isnan(a[list(long_)]).all()
    t0, t1 = long_[0] / FPS, long_[-1] / FPS
    assert not np.any((kin.beats["start"] < t1) & (kin.beats["end"] > t0))
    assert abs(np.median(kin.beats["frequency"]) - 3.3) / 3.3 < 0.02
    # Lowering the threshold brings the low-confidence frames back.
    kin2 = compute_kinematics(motion, KinematicsParams(min_confidence=0.1))
    assert kin2.valid[[i for i in long_ if i % 2]].all()


def test_units_in_mm() -> None:
    g = _swim(5, STRAIGHT, seconds=3.0)
    px = compute_kinematics(g.truth)
    mm = compute_kinematics(g.truth, KinematicsParams(px_per_mm=4.0))
    assert mm.unit == "mm"
    assert mm.body_length == pytest.approx(px.body_length / 4.0)
    assert np.nanmedian(mm.speed) == pytest.approx(np.nanmedian(px.speed) / 4.0)
    assert np.nanmedian(mm.curvature) == pytest.approx(np.nanmedian(px.curvature) * 4.0)
    assert np.allclose(mm.beats["frequency"], px.beats["frequency"])
    assert np.allclose(mm.tail_angle, px.tail_angle, equal_nan=True)
    ds = mm.to_dataset()
    assert ds["speed"].attrs["units"] == "mm/s" and ds["curvature"].attrs["units"] == "1/mm"
    assert ds.sizes["time"] == len(g.truth.frames) and ds.sizes["point"] == 21


def test_swim_and_rest_bouts() -> None:
    g = _swim(6, STRAIGHT, seconds=2.0)
    still = g.truth.frames[-1].pose
    n = len(g.truth.frames)
    frames = list(g.truth.frames) + [
        MotionFrame(index=n + i, time=(n + i) / FPS, pose=still) for i in range(60)
    ]
    motion = Motion(
        source=replace(g.truth.source, frame_count=len(frames)), params=g.truth.params, frames=frames
    )
    kin = compute_kinematics(motion)
    kinds = [b["kind"] for b in kin.bouts]
    assert kinds == ["swim", "rest"]
    assert abs(kin.bouts[1]["start"] - 2.0) < 0.35


def test_report_files_and_cli(tmp_path) -> None:  # type: ignore[no-untyped-def]
    pytest.importorskip("matplotlib")
    from fishmocap.cli import main
    from fishmocap.io.motionfile import save_motion

    g = _swim(7, STRAIGHT, seconds=3.0)
    mpath = tmp_path / "fish.motion.json"
    save_motion(g.truth, mpath)
    out = tmp_path / "report"
    assert main(["kinematics", str(mpath), "-o", str(out), "--px-per-mm", "2"]) == 0
    for name in ("per_frame.csv", "beats.csv", "bouts.csv", "summary.json", "summary.csv", "trajectory.png",
                 "tail_angle.png", "curvature.png", "summary.png", "summary.pdf"):  # fmt: skip
        assert (out / name).stat().st_size > 100 or name == "bouts.csv", name
    assert (out / "summary.png").read_bytes()[:4] == b"\x89PNG" and (out / "summary.pdf").read_bytes()[
        :4
    ] == b"%PDF"
    rows = list(csv.DictReader((out / "per_frame.csv").open()))
    assert len(rows) == len(g.truth.frames)
    assert {"time_s", "speed_mm_per_s", "tail_angle_deg", "curvature_1_per_mm", "fin_angle_left_deg"} <= set(
        rows[0]
    )
    beats = list(csv.DictReader((out / "beats.csv").open()))
    assert abs(np.median([float(b["frequency_hz"]) for b in beats]) - 3.3) < 0.066
    s = json.loads((out / "summary.json").read_text())
    assert s["unit"] == "mm" and abs(s["body_length_mm"] - g.body_length / 2) < 1.0
    assert not list(out.glob(".*part*"))  # every file written atomically


def test_bad_input_is_one_line(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    from fishmocap.cli import main

    bad = tmp_path / "bad.motion.json"
    bad.write_text("{not json")
    assert main(["kinematics", str(bad), "-o", str(tmp_path / "r")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("fishmocap: error:") and "\n" not in err
    assert not (tmp_path / "r").exists()


def test_missing_matplotlib_is_a_one_line_error(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from fishmocap.science import plots

    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(MissingDependencyError, match=r"fishmocap\[kinematics\]"):
        plots.require_matplotlib()


def test_import_needs_no_optional_extras() -> None:
    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in ('dask', 'distributed', 'matplotlib', 'xarray'):\n"
        "            raise ImportError(name)\n"
        "sys.meta_path.insert(0, Block())\n"
        "import fishmocap, fishmocap.cli, fishmocap.batch\n"
        "import fishmocap.science.kinematics, fishmocap.science.plots\n"
        "from fishmocap.cli import main\n"
        "sys.exit(main(['batch', 'x.mp4', '-o', 'out-never-made']))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 1, r.stderr
    assert (
        r.stderr.strip()
        == "fishmocap: error: batch runs need Dask distributed: pip install 'fishmocap[batch]'"
    )
