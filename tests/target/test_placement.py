"""Model building says when it is unsure of the head/tail placement (issue 14).

The bundled cartoon fish is placed surely (confidence 1); the same rest pose with its
axis moved half a body length off the body, or head and tail pulled together, is not;
the twemoji tropical fish (whose head the extractor puts on the lower tail lobe) warns,
and ``fishmocap model`` prints the warning as one line.
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import fishmocap
from fishmocap.target.build import UNSURE_BELOW, build_model, placement_confidence

CARTOON = Path(fishmocap.__file__).parent / "data" / "cartoon_fish.png"


@pytest.fixture(scope="module")
def cartoon():
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # a sure placement warns nothing
        return build_model(CARTOON, density=0.3)


def test_cartoon_is_sure(cartoon) -> None:
    pc = cartoon.meta["placement"]
    assert pc["confidence"] == 1.0 and pc["axis_inside"] > 0.9 and pc["span"] > 0.85


def test_an_axis_off_the_body_or_a_short_span_is_unsure(cartoon) -> None:
    r, bl = cartoon.rest, cartoon.skeleton.body_len
    off = np.array([0.0, 0.6 * bl])  # the whole axis moved below the belly
    moved = replace(
        r,
        center=r.center + off,
        up_axis=r.up_axis + off,
        low_axis=r.low_axis + off,
    )
    assert placement_confidence(moved, bl)["confidence"] == 0.0
    mid = 0.5 * (r.head + r.tail)
    short = replace(r, head=mid + 0.15 * (r.head - mid), tail=mid + 0.15 * (r.tail - mid))
    pc = placement_confidence(short, bl)
    assert pc["span"] < 0.2 and pc["confidence"] == 0.0


def test_tropical_fish_warns_and_the_cli_says_so(shared_data, tmp_path) -> None:

    pic = shared_data / "pictures" / "twemoji-1f420_tropical_fish.png"
    with pytest.warns(UserWarning, match="unsure of the head/tail placement"):
        m = build_model(pic, density=0.3)
    assert m.meta["placement"]["confidence"] < UNSURE_BELOW
    assert any("unsure" in n for n in m.meta["notes"])
    for name in ("twemoji-1f41f_fish.png", "twemoji-1f9dc-200d-2640-fe0f_mermaid.png"):
        with warnings.catch_warnings():
            warnings.simplefilter("error", UserWarning)
            assert (
                build_model(shared_data / "pictures" / name, density=0.3).meta["placement"]["confidence"]
                >= UNSURE_BELOW
            )


def test_cli_prints_the_unsure_placement_as_one_line(shared_data, tmp_path, capsys) -> None:
    from fishmocap.cli import main

    pic = shared_data / "pictures" / "twemoji-1f420_tropical_fish.png"
    assert main(["model", str(pic), "-o", str(tmp_path / "t.fishmodel"), "--density", "0.3"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert any(line.startswith("warning: ") and "--points" in line for line in err), err
