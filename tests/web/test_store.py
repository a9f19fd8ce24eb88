"""The edit store and session: persistence, undo/redo, validation (no server, no browser)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fishmocap.errors import FormatError
from fishmocap.retarget.edits import load_edits
from fishmocap.web.project import dump_edits, load_edits_doc, validate_edit
from fishmocap.web.store import EditStore, SessionStore


def make_store(tmp_path: Path) -> EditStore:
    return EditStore(
        tmp_path / "edits.json",
        tmp_path / ".editor" / "history.json",
        validate=validate_edit,
        dump=dump_edits,
        load=load_edits_doc,
    )


def edit(frame: int = 3, point: str = "l_fin", x: float = 10.0, **kw) -> dict:
    return {"frame": frame, "point": point, "target": [x, 20.0], "space": "model", "span": 4, **kw}


def test_add_update_delete_and_reload(tmp_path: Path) -> None:
    s = make_store(tmp_path)
    assert s.add(edit()) == 0
    assert s.add(edit(frame=7, point="tail")) == 1
    s.update(0, {"span": 2})
    assert [e["span"] for e in s.list()] == [2.0, 4.0]
    s.delete(1)
    again = make_store(tmp_path)  # a new process reading the same folder
    assert again.list() == s.list()
    assert again.list()[0]["target"] == [10.0, 20.0]


def test_file_is_what_fishmocap_retarget_reads(tmp_path: Path) -> None:
    s = make_store(tmp_path)
    s.add(edit(point="up_axis[1]"))
    loaded = load_edits(tmp_path / "edits.json")
    assert len(loaded) == 1 and loaded[0].point == "up_axis[1]" and loaded[0].span == 4.0
    assert json.loads((tmp_path / "edits.json").read_text())["format"] == "fishmocap.edits"


def test_same_point_same_frame_replaces(tmp_path: Path) -> None:
    s = make_store(tmp_path)
    s.add(edit(x=1.0))
    assert s.add(edit(x=5.0)) == 0
    assert len(s.list()) == 1 and s.list()[0]["target"][0] == 5.0
    assert s.undo() and s.list()[0]["target"][0] == 1.0


def test_undo_redo_survive_restart(tmp_path: Path) -> None:
    s = make_store(tmp_path)
    s.add(edit(frame=1))
    s.add(edit(frame=2))
    s.delete(0)
    assert [e["frame"] for e in s.list()] == [2.0]
    s2 = make_store(tmp_path)
    assert s2.undo() and [e["frame"] for e in s2.list()] == [1.0, 2.0]
    assert s2.undo() and [e["frame"] for e in s2.list()] == [1.0]
    assert s2.redo() and [e["frame"] for e in s2.list()] == [1.0, 2.0]
    s3 = make_store(tmp_path)
    assert s3.state()["can_redo"] and s3.state()["can_undo"]
    assert s3.undo() and s3.undo() and s3.list() == []
    assert not s3.undo()
    s3.add(edit(frame=9))  # a new change clears redo
    assert not s3.state()["can_redo"]


def test_history_of_other_edits_is_dropped(tmp_path: Path) -> None:
    s = make_store(tmp_path)
    s.add(edit(frame=1))
    s.add(edit(frame=2))
    # someone else rewrites edits.json: the undo stack no longer belongs to it
    (tmp_path / "edits.json").write_text(json.dumps(dump_edits([validate_edit(edit(frame=5))])))
    s2 = make_store(tmp_path)
    assert [e["frame"] for e in s2.list()] == [5.0]
    assert not s2.state()["can_undo"]


def test_damaged_history_costs_only_undo(tmp_path: Path) -> None:
    s = make_store(tmp_path)
    s.add(edit())
    (tmp_path / ".editor" / "history.json").write_text("{not json")
    s2 = make_store(tmp_path)
    assert len(s2.list()) == 1 and not s2.state()["can_undo"]


def test_bad_edits_are_rejected_with_a_message(tmp_path: Path) -> None:
    s = make_store(tmp_path)
    for bad, word in [
        ({"frame": 1, "point": "nose", "target": [1, 2]}, "point"),
        ({"frame": 1, "point": "head", "target": [1]}, "target"),
        ({"frame": 1, "point": "head", "target": [1, 2], "span": -1}, "span"),
        ({"frame": 1, "point": "head", "target": [1, 2], "space": "x"}, "space"),
        ({"frame": 1, "point": "head", "target": [1, 2], "colour": 3}, "unknown"),
        ([1, 2], "object"),
    ]:
        with pytest.raises(ValueError, match=word):
            s.add(bad)
    assert s.list() == [] and not (tmp_path / "edits.json").exists()
    with pytest.raises(KeyError):
        s.delete(0)


def test_corrupt_edits_file_is_a_format_error(tmp_path: Path) -> None:
    (tmp_path / "edits.json").write_text("[{")
    with pytest.raises(FormatError, match="edits.json"):
        make_store(tmp_path)


def test_no_temporary_files_left(tmp_path: Path) -> None:
    s = make_store(tmp_path)
    for i in range(5):
        s.add(edit(frame=i))
    s.undo()
    leftovers = [p.name for p in tmp_path.rglob("*") if ".part" in p.name]
    assert leftovers == []


def test_session_round_trip_and_checks(tmp_path: Path) -> None:
    ss = SessionStore(tmp_path / ".editor" / "session.json")
    assert ss.get()["frame"] == 0
    ss.update({"frame": 12, "span": 3, "model": "carp"})
    assert SessionStore(tmp_path / ".editor" / "session.json").get()["frame"] == 12
    for bad in ({"frame": -1}, {"frame": "3"}, {"span": True}, {"zoom": 2}, [1]):
        with pytest.raises(ValueError):
            ss.update(bad)
    (tmp_path / ".editor" / "session.json").write_text("garbage")
    assert SessionStore(tmp_path / ".editor" / "session.json").get()["frame"] == 0
