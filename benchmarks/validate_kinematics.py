"""Validate the swimming kinematics against what the generator knows, per seed.

For each seed and scenario (a straight swim and one with turns) the generator's swim is
set to beat its tail at exactly ``f`` Hz and its fins at ``g`` Hz
(``SwimParams(tail_beat_hz=(f, f), fin_hz=(g, g))``); the tail tip's true lateral
excursion is measured from the generator's own path (see fishmocap.science.truth). The
kinematics run on

* the truth motion (the exact poses, in a frame so big no wall is ever near), and
* the motion captured from a generated video of the same swim (walls included: the
  fish slows down and turns near them, its frequency stays ``f``),

and the script prints the errors of the median tail-beat frequency, of the tail-tip
amplitude (median over beats of measured / true, the truth taken over the same beats)
and of the fin-beat frequency. Targets: frequency within 2 %, amplitude within 5 %.

    python benchmarks/validate_kinematics.py --seeds 0 1 2 --seconds 8
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from fishmocap.capture.pipeline import CaptureParams
from fishmocap.io.videocapture import capture_video
from fishmocap.science.kinematics import compute_kinematics
from fishmocap.science.truth import fundamental_amplitude, generator_swim
from fishmocap.synth import SwimParams, generate_fish_video

SCENARIOS = {
    "straight": SwimParams(tail_beat_hz=(3.3, 3.3), fin_hz=(1.3, 1.3), speed_variation=0.0, turn_rate=0.0),
    "turns": SwimParams(tail_beat_hz=(2.7, 2.7), fin_hz=(1.1, 1.1), speed_variation=0.0, turn_rate=1.5),
}


def errors(kin, g, sp: SwimParams, fps: float) -> dict[str, float]:  # type: ignore[no-untyped-def]
    f_true = sp.tail_beat_hz[0]
    t = np.arange(len(g.tail_lateral)) / fps
    truth = np.array(
        [
            fundamental_amplitude(t, g.tail_lateral, s, e, f_true)
            for s, e in zip(kin.beats["start"], kin.beats["end"], strict=True)
        ]
    )
    ok = np.isfinite(kin.beats["tail_amplitude"]) & (truth > 0)
    f = float(np.median(kin.beats["frequency"])) if kin.n_beats else float("nan")
    ratio = kin.beats["tail_amplitude"][ok] / truth[ok]
    return {
        "beats": kin.n_beats,
        "f_true": f_true,
        "f": f,
        "f_err": abs(f - f_true) / f_true,
        "amp_true": float(np.median(truth[ok])) / g.body_length if ok.any() else float("nan"),
        "amp": float(np.median(kin.beats["tail_amplitude"][ok])) / g.body_length
        if ok.any()
        else float("nan"),
        "amp_err": abs(float(np.median(ratio)) - 1.0) if ok.any() else float("nan"),
        "fin_err": float(np.max(np.abs(kin.fin_beat_frequency - sp.fin_hz[0]) / sp.fin_hz[0])),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--size", default="640x360", help="video size for the captured runs")
    ap.add_argument("--no-video", action="store_true", help="truth motions only (fast)")
    a = ap.parse_args(argv)
    w, h = (int(v) for v in a.size.split("x"))
    print(
        f"{'scenario':<9} {'seed':>4} {'motion':<8} {'beats':>5} {'f true':>7} {'f':>7} {'f err':>6} "
        f"{'amp true':>8} {'amp':>7} {'amp err':>7} {'fin err':>7}   (amp in BL)"
    )
    worst = {"f_err": 0.0, "amp_err": 0.0}
    with tempfile.TemporaryDirectory() as tmp:
        for name, sp in SCENARIOS.items():
            for seed in a.seeds:
                runs = []
                g = generator_swim(seed=seed, seconds=a.seconds, fps=a.fps, width=4000, height=4000,
                                   body_length=100, swim_params=sp)  # fmt: skip
                runs.append(("truth", compute_kinematics(g.truth), g))
                if not a.no_video:
                    t0 = time.perf_counter()
                    video = generate_fish_video(Path(tmp) / f"{name}{seed}.mp4", width=w, height=h, fps=a.fps,
                                                seconds=a.seconds, seed=seed, swim_params=sp)  # fmt: skip
                    gv = generator_swim(
                        seed=seed, seconds=a.seconds, fps=a.fps, width=w, height=h, swim_params=sp
                    )
                    same = all(
                        np.allclose(x.pose.medial_axis, y.pose.medial_axis)
                        for x, y in zip(video.truth.frames, gv.truth.frames, strict=True)
                    )
                    if not same:
                        print("the generator replay differs from the video's truth", file=sys.stderr)
                        return 2
                    motion = capture_video(video.path, CaptureParams(), progress=False)
                    runs.append(("captured", compute_kinematics(motion), gv))
                    del t0
                for label, kin, gg in runs:
                    e = errors(kin, gg, sp, a.fps)
                    worst["f_err"] = max(worst["f_err"], e["f_err"])
                    worst["amp_err"] = max(worst["amp_err"], e["amp_err"])
                    print(
                        f"{name:<9} {seed:>4} {label:<8} {e['beats']:>5} {e['f_true']:>7.3f} {e['f']:>7.3f} "
                        f"{100 * e['f_err']:>5.2f}% {e['amp_true']:>8.4f} {e['amp']:>7.4f} {100 * e['amp_err']:>6.2f}% "
                        f"{100 * e['fin_err']:>6.1f}%",
                        flush=True,
                    )
    ok = worst["f_err"] < 0.02 and worst["amp_err"] < 0.05
    print(
        f"worst: frequency {100 * worst['f_err']:.2f} % (target 2 %), amplitude {100 * worst['amp_err']:.2f} % "
        f"(target 5 %): {'PASS' if ok else 'FAIL'}"
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
