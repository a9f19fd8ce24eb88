"""The editor's retarget options are RetargetParams: every CLI option works, end to end.

A project whose project.json sets ``smooth: rts`` and ``angles: relative`` (both refused
or missing before RetargetParams) animates exactly as ``fishmocap retarget`` with the same
flags and as the workflow with the same RetargetParams: arrays equal, no mock.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fishmocap.cli import main
from fishmocap.errors import FormatError
from fishmocap.io.modelfile import load_model
from fishmocap.io.motionfile import load_motion
from fishmocap.retarget.params import RetargetParams
from fishmocap.retarget.twolevel import retarget_motion
from fishmocap.web.project import Project, read_layout
from fishmocap.workflows import retarget_to_file

OPTIONS = {"smooth": "rts", "angles": "relative", "interp": 2}
FLAGS = ["--smooth", "rts", "--angles", "relative", "--interp", "2"]


def _set_retarget(root: Path, block: dict) -> None:
    doc = (
        json.loads((root / "project.json").read_text())
        if (root / "project.json").exists()
        else {
            "format": "fishmocap.project",
            "version": 1,
            "video": "fish.mp4",
            "motion": "fish.motion.json",
            "models": {"carp": "carp.fishmodel"},
        }
    )
    doc["retarget"] = block
    (root / "project.json").write_text(json.dumps(doc))


def test_rts_and_relative_angles_in_the_editor_match_cli_and_workflow(project_dir: Path) -> None:
    _set_retarget(project_dir, OPTIONS)
    params = RetargetParams(**OPTIONS)  # type: ignore[arg-type]
    assert read_layout(project_dir).retarget == params
    project = Project(project_dir)
    anim = project.animation("carp")
    assert anim.meta["smooth"] == "rts" and anim.meta["angles"] == "relative" and anim.meta["interp"] == 2

    motion = load_motion(project_dir / "fish.motion.json")
    model = load_model(project_dir / "carp.fishmodel")
    direct = retarget_motion(motion, model, params, progress=False)
    np.testing.assert_array_equal(anim.vertices, direct.vertices)
    wf = retarget_to_file(
        project_dir / "fish.motion.json",
        project_dir / "carp.fishmodel",
        project_dir / "wf.json",
        params,
        progress=False,
    )["animation"]
    np.testing.assert_array_equal(anim.vertices, wf.vertices)
    for k in anim.controls:
        np.testing.assert_array_equal(anim.controls[k], wf.controls[k])
    # the options change the result (so the comparison could fail)
    plain = retarget_motion(motion, model, interp=2, progress=False)
    assert np.abs(plain.vertices - anim.vertices).max() > 0.1

    # the editor's export and the command line write the same control points
    exported = project.export("carp", "json")
    cli_out = project_dir / "cli.json"
    rc = main(
        [
            "retarget",
            str(project_dir / "fish.motion.json"),
            str(project_dir / "carp.fishmodel"),
            "-o",
            str(cli_out),
            "--no-progress",
            *FLAGS,
        ]
    )
    assert rc == 0
    assert json.loads(exported.read_text())["frames"] == json.loads(cli_out.read_text())["frames"]


def test_preview_with_relative_angles_is_the_saved_key_frame(project_dir: Path) -> None:
    _set_retarget(project_dir, {"angles": "relative", "interp": 0, "smooth": "none"})
    project = Project(project_dir)
    anim = project.animation("carp")
    frame = 10
    pos = anim.controls["head"][frame]  # dragged nowhere: the frame as it is
    got = project.preview("carp", frame, "head", [float(pos[0]), float(pos[1])], "model")
    want = np.round(anim.vertices[frame].astype(np.float64), 3).ravel()
    np.testing.assert_allclose(got["vertices"], want, atol=2e-3)


def test_every_retarget_option_is_accepted_and_bad_ones_are_one_line(project_dir: Path) -> None:
    block = {
        **RetargetParams(fin_clamp="always", max_gap=3, kalman={"angle_accel": 50.0}).to_dict(),  # type: ignore[arg-type]
        "background": "video",
    }
    _set_retarget(project_dir, block)
    lay = read_layout(project_dir)
    assert lay.retarget.fin_clamp == "always" and lay.retarget.kalman.angle_accel == 50.0
    assert lay.background == "video"
    assert lay.retarget_json() == block
    _set_retarget(project_dir, {"smooth": "gauss"})
    with pytest.raises(
        FormatError, match=r"project.json: retarget.smooth: expected one of 'kalman', 'rts', 'none'"
    ):
        read_layout(project_dir)
    _set_retarget(project_dir, {"interpolate": 2})
    with pytest.raises(FormatError, match="unknown 'interpolate'"):
        read_layout(project_dir)
