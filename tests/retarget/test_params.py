"""RetargetParams: one definition of every retarget option, checked, and what reads it."""

from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from fishmocap.cli import CLI_OPTIONS, _retarget_params, build_parser
from fishmocap.retarget.params import (
    DOC_BLOCKS,
    RetargetError,
    RetargetParams,
    doc_block,
    option_spec,
)
from fishmocap.retarget.smoothing import KalmanParams
from fishmocap.retarget.twolevel import retarget_motion

from ._fish import fish_model, swim_motion

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    ("changes", "needle"),
    [
        ({"interp": -1}, "interp: expected a whole number in 0..30, got -1"),
        ({"interp": 31}, "interp: expected a whole number in 0..30, got 31"),
        ({"interp": 1.5}, "interp: expected a whole number"),
        ({"interp": True}, "interp: expected a whole number"),
        ({"smooth": "gauss"}, "smooth: expected one of 'kalman', 'rts', 'none', got 'gauss'"),
        ({"deform": "bendy"}, "deform: expected one of 'rigid', 'similarity', 'affine', got 'bendy'"),
        ({"first_frame": -1}, "first_frame: expected a whole number in 0..1000000000 or None, got -1"),
        ({"angles": "sideways"}, "angles: expected one of 'auto', 'absolute', 'relative', got 'sideways'"),
        ({"upright": "flip"}, "upright: expected one of 'mirror', 'rotate' or None, got 'flip'"),
        ({"max_gap": -2}, "max_gap: expected a whole number"),
        ({"kalman": {"noise": 1.0}}, "kalman: unknown 'noise'"),
        ({"kalman": {"angle_noise": -1.0}}, "kalman: KalmanParams.angle_noise: expected a number >= 0"),
        ({"kalman": 3}, "kalman: expected KalmanParams or an object of its numbers, got 3"),
        ({"alpha": 0.0}, "alpha: expected a number in (0, 10], got 0.0"),
        ({"alpha": float("nan")}, "alpha: expected a number in (0, 10]"),
        ({"fin_margin": 95.0}, "fin_margin: expected a number in 0..90 degrees or None, got 95.0"),
        ({"fin_limit": "30"}, "fin_limit: expected a number in 0..180 degrees or None, got '30'"),
        ({"fin_clamp": "never"}, "fin_clamp: expected one of 'on_fold', 'always', got 'never'"),
        ({"untangle": 1}, "untangle: expected true or false, got 1"),
        ({"straighten": "yes"}, "straighten: expected true or false, got 'yes'"),
    ],
)
def test_a_bad_option_is_one_line_naming_it_expected_and_got(changes: dict, needle: str) -> None:
    with pytest.raises(RetargetError) as exc:
        RetargetParams(**changes)
    msg = str(exc.value)
    assert needle in msg and "\n" not in msg
    # the same check whichever way the option arrives
    with pytest.raises(RetargetError, match=list(changes)[0]):
        RetargetParams().replace(**changes)
    with pytest.raises(RetargetError, match=list(changes)[0]):
        RetargetParams.from_dict(changes)


def test_unknown_options_are_named() -> None:
    with pytest.raises(RetargetError, match="unknown 'smoothing'; expected one of alpha, angles"):
        RetargetParams.from_dict({"smoothing": "rts"})
    with pytest.raises(RetargetError, match="unknown 'interpolate'"):
        retarget_motion(swim_motion(n=3), fish_model(), interpolate=2, progress=False)


def test_round_trip_through_json_and_numpy_integers() -> None:
    p = RetargetParams(
        interp=np.int64(2),
        smooth="rts",
        angles="relative",
        first_frame=3,
        upright="rotate",
        kalman=KalmanParams(angle_accel=50.0),
        fin_margin=None,
        alpha=2,
    )
    assert type(p.interp) is int and type(p.alpha) is float
    doc = json.loads(json.dumps(p.to_dict()))
    assert RetargetParams.from_dict(doc) == p
    assert RetargetParams.from_dict({}) == RetargetParams()


def test_every_field_has_a_definition_the_cli_and_docs_read() -> None:
    for f in fields(RetargetParams):
        s = option_spec(f.name)
        assert s.help and s.kind in ("int", "float", "bool", "choice", "kalman")
        assert RetargetParams(**{f.name: s.default}) == RetargetParams()


def test_the_cli_flags_are_built_from_retarget_params() -> None:
    parser = build_parser()
    args = parser.parse_args(["retarget", "m.motion.json", "c.fishmodel", "-o", "x.mp4"])
    assert _retarget_params(args) == RetargetParams(angles="auto")  # the CLI's own default
    args = parser.parse_args(
        [
            "retarget",
            "m",
            "c",
            "-o",
            "x.mp4",
            "--smooth",
            "rts",
            "--angles",
            "relative",
            "--interp",
            "2",
            "--first-frame",
            "4",
            "--upright",
            "rotate",
            "--deform",
            "affine",
        ]
    )
    want = RetargetParams(
        smooth="rts", angles="relative", interp=2, first_frame=4, upright="rotate", deform="affine"
    )
    assert _retarget_params(args) == want
    sub = next(a for a in parser._actions if a.dest == "command").choices["retarget"]  # type: ignore[union-attr]
    for name in CLI_OPTIONS:
        act = next(a for a in sub._actions if a.dest == name)
        s = option_spec(name)
        assert act.default == s.cli_default and (act.choices is None or tuple(act.choices) == s.choices)
    assert option_spec("angles").cli_default == "auto" != RetargetParams().angles  # the CLI picks


def test_the_docs_list_every_option_with_its_default_and_choices() -> None:
    for rel, marker, make in DOC_BLOCKS:
        text = (ROOT / rel).read_text(encoding="utf-8")
        a, b = doc_block(text, marker)
        assert text[a:b] == make(), (
            f"{rel}: run `python -m fishmocap.retarget.params` from the repository root"
        )
    table = (ROOT / "docs/retargeting.md").read_text(encoding="utf-8")
    for f in fields(RetargetParams):
        s = option_spec(f.name)
        row = next(ln for ln in table.splitlines() if ln.startswith(f"| `{f.name}`"))
        for c in s.choices or ():
            assert f"`{c}`" in row
    editor = (ROOT / "docs/editor.md").read_text(encoding="utf-8")
    a, b = doc_block(editor, "project-retarget-json")
    block = json.loads(editor[a:b].strip().removeprefix("```json").removesuffix("```"))
    assert set(block) == {f.name for f in fields(RetargetParams)} | {"background"}
    block.pop("background")
    assert RetargetParams.from_dict(block) == RetargetParams()


def test_keywords_and_the_dataclass_give_the_same_animation() -> None:
    motion, model = swim_motion(n=8), fish_model()
    p = RetargetParams(interp=1, smooth="rts", angles="relative")
    a = retarget_motion(motion, model, p, progress=False)
    b = retarget_motion(motion, model, interp=1, smooth="rts", angles="relative", progress=False)
    c = retarget_motion(
        motion, model, RetargetParams(interp=1), smooth="rts", angles="relative", progress=False
    )
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.vertices, c.vertices)
    assert a.meta["smooth"] == "rts" and a.meta["angles"] == "relative"


def test_the_live_loop_takes_retarget_params_and_refuses_offline_only_options() -> None:
    from fishmocap.capture.pipeline import CaptureParams
    from fishmocap.errors import FishmocapError
    from fishmocap.live.loop import LivePipeline

    for p in (RetargetParams(smooth="rts"), RetargetParams(angles="relative")):
        with pytest.raises(FishmocapError, match="live: retarget: .*expected smooth 'kalman' or 'none'"):
            LivePipeline(object(), fish_model(), CaptureParams(), retarget=p, prime=False)
