"""Model building says when it is unsure of the head/tail placement (issue 14).

The bundled cartoon fish is placed surely (confidence 1); the same rest pose with its
axis moved half a body length off the body, or head and tail pulled together, is not;
a fish curled into a C (benchmarks/_curled.py: its medial axis leaves the outline) warns,
and ``fishmocap model`` prints the warning as one line.

The twemoji tropical fish, whose head the extractor put on the lower tail lobe (its
tail on the dorsal fin, ``r_fin`` at the mouth), is placed right by the search over the
outline's corners: head at the mouth, tail between the caudal lobes, fin tips on the
dorsal and ventral fins, checked against positions read off the picture by hand.
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import fishmocap
from fishmocap.errors import FormatError
from fishmocap.target.build import UNSURE_BELOW, build_model, head_is_blunt, placement_confidence

CARTOON = Path(fishmocap.__file__).parent / "data" / "cartoon_fish.png"
TROPICAL = "twemoji-1f420_tropical_fish.png"
#: read off the 512x512 picture by hand: the lips' middle, the caudal fork's lobes' midpoint
#: (the paper's tail, §IV B), the dorsal and ventral fins' tips
TROPICAL_TRUTH = {
    "head": (4.0, 308.0),
    "tail": (502.0, 270.0),
    "dorsal": (378.0, 4.0),
    "ventral": (380.0, 505.0),
}


def _curled(shared_data: Path, tmp_path: Path) -> Path:
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "_curled", Path(__file__).parents[2] / "benchmarks" / "_curled.py"
    )
    mod = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return mod.curled_picture(shared_data / mod.SOURCE, tmp_path / "curled.png")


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


def test_curled_fish_warns(shared_data, tmp_path) -> None:
    with pytest.warns(UserWarning, match="unsure of the head/tail placement"):
        m = build_model(_curled(shared_data, tmp_path), density=0.3)
    assert m.meta["placement"]["confidence"] < UNSURE_BELOW
    assert any("unsure" in n for n in m.meta["notes"])
    # the search found nothing surer with its head where the extractor put it: kept as is
    assert m.meta["placement_search"]["changed"] is False
    for name in ("twemoji-1f41f_fish.png", "twemoji-1f9dc-200d-2640-fe0f_mermaid.png"):
        with warnings.catch_warnings():
            warnings.simplefilter("error", UserWarning)
            m = build_model(shared_data / "pictures" / name, density=0.3)
        assert m.meta["placement"]["confidence"] >= UNSURE_BELOW and "placement_search" not in m.meta


def test_tropical_fish_is_placed_right(shared_data) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # placed surely: no warning
        m = build_model(shared_data / "pictures" / TROPICAL, density=0.3)
    r, bl = m.rest, m.skeleton.body_len
    t = {k: np.asarray(v) for k, v in TROPICAL_TRUTH.items()}
    assert np.hypot(*(r.head - t["head"])) < 0.08 * bl  # was on the lower tail lobe (502, 411)
    assert np.hypot(*(r.tail - t["tail"])) < 0.08 * bl  # was on the dorsal fin (402, 110)
    fins = sorted([r.l_fin, r.r_fin], key=lambda p: p[1])  # r_fin was at the mouth (1, 338)
    assert np.hypot(*(fins[0] - t["dorsal"])) < 0.1 * bl and np.hypot(*(fins[1] - t["ventral"])) < 0.1 * bl
    assert m.meta["placement"]["confidence"] == 1.0
    assert m.meta["placement_search"] == {"first_confidence": 0.234, "changed": True, "confidence": 1.0}
    assert head_is_blunt(r) and not head_is_blunt(replace(r, medial_axis=r.medial_axis[::-1]))


def test_cli_prints_the_unsure_placement_as_one_line(shared_data, tmp_path, capsys) -> None:
    from fishmocap.cli import main

    pic = _curled(shared_data, tmp_path)
    assert main(["model", str(pic), "-o", str(tmp_path / "t.fishmodel"), "--density", "0.3"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert any(line.startswith("warning: ") and "--points" in line for line in err), err


def test_head_and_tail_points_name_the_ends(shared_data, cartoon, tmp_path) -> None:
    """``--head X,Y`` / ``--tail X,Y``: the end nearest the point is that end, without the
    search: the tropical fish's first placement (head on the lower tail lobe) is right
    with the lips as ``head``; the cartoon turned round by a ``head`` on its tail, or a
    ``tail`` on its head; a 3D mesh refuses them in one line."""
    from fishmocap.cli import main

    t = {k: np.asarray(v) for k, v in TROPICAL_TRUTH.items()}
    m = build_model(shared_data / "pictures" / TROPICAL, density=0.3, head=TROPICAL_TRUTH["head"])
    r, bl = m.rest, m.skeleton.body_len
    assert np.hypot(*(r.head - t["head"])) < 0.08 * bl and np.hypot(*(r.tail - t["tail"])) < 0.08 * bl
    assert "placement_search" not in m.meta
    c, cbl = cartoon.rest, cartoon.skeleton.body_len
    for kw in ({"head": tuple(c.tail)}, {"tail": tuple(c.head)}):
        turned = build_model(CARTOON, density=0.3, **kw).rest
        assert np.hypot(*(turned.tail - c.head)) < 0.05 * cbl  # the old head is the tail
        assert np.hypot(*(turned.head - c.tail)) < 0.35 * cbl  # a tip of the caudal fin
    same = build_model(CARTOON, density=0.3, head=tuple(c.head), tail=tuple(c.tail)).rest
    assert np.allclose(same.head, c.head) and np.allclose(same.tail, c.tail)
    out = tmp_path / "t.fishmodel"
    args = ["model", str(CARTOON), "-o", str(out), "--density", "0.3", "--tail", f"{c.head[0]},{c.head[1]}"]
    assert main(args) == 0 and out.is_file()
    with pytest.raises(FormatError, match="head/tail points are for pictures"):
        build_model(shared_data / "models3d" / "blub" / "fish_low_resolution.obj", head=(0.0, 0.0))
