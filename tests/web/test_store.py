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
        tmp_path / ".editor" / "history.log",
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
    (tmp_path / ".editor" / "history.log").write_text("{not json")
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


# -- the undo history as an append-only log (issue 16, item 4) -----------------------------
def test_history_costs_a_line_per_edit_and_undo_is_fast(tmp_path: Path) -> None:
    import time

    s = make_store(tmp_path)
    log = tmp_path / ".editor" / "history.log"
    sizes = []
    for i in range(400):
        s.add(edit(frame=i, x=float(i)))
        sizes.append(log.stat().st_size)
    first = (sizes[19] - sizes[9]) / 10
    late = (sizes[399] - sizes[389]) / 10
    assert late < 1.2 * first and sizes[-1] < 400 * 1000, (first, late, sizes[-1])  # was MBs
    t0 = time.perf_counter()
    for _ in range(200):
        assert s.undo()
    assert time.perf_counter() - t0 < 10  # was 148 s for 200 undos at ~750 edits
    assert len(s.list()) == 200
    again = make_store(tmp_path)
    assert again.list() == s.list() and again.state()["can_redo"] and again.state()["can_undo"]
    assert again.redo() and len(again.list()) == 201


def test_kill_between_the_log_and_the_edits_keeps_the_history(tmp_path: Path) -> None:
    s = make_store(tmp_path)
    s.add(edit(frame=1))
    s.add(edit(frame=2))
    before = (tmp_path / "edits.json").read_bytes()
    s.add(edit(frame=3))
    # kill -9 after the log line, before edits.json was replaced: the old edits.json stays
    (tmp_path / "edits.json").write_bytes(before)
    s2 = make_store(tmp_path)
    assert [e["frame"] for e in s2.list()] == [1.0, 2.0]
    assert s2.undo() and [e["frame"] for e in s2.list()] == [1.0]
    s2.add(edit(frame=4))
    # killed half-way through appending a line: the torn line is ignored
    with open(tmp_path / ".editor" / "history.log", "ab") as f:
        f.write(b'{"op":"do","cha')
    s3 = make_store(tmp_path)
    assert [e["frame"] for e in s3.list()] == [1.0, 4.0]
    assert s3.undo() and s3.undo() and s3.list() == []
    assert s3.redo() and s3.redo() and [e["frame"] for e in s3.list()] == [1.0, 4.0]


def test_a_failed_write_changes_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from fishmocap.web import store as store_mod

    s = make_store(tmp_path)
    s.add(edit(frame=1))
    log = (tmp_path / ".editor" / "history.log").read_bytes()

    def full(*a: object, **k: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(store_mod, "write_text_atomic", full)
    with pytest.raises(OSError):
        s.add(edit(frame=2))
    with pytest.raises(OSError):
        s.undo()
    assert [e["frame"] for e in s.list()] == [1.0] and s.state()["can_undo"]
    assert (tmp_path / ".editor" / "history.log").read_bytes() == log
    monkeypatch.undo()
    assert s.undo() and s.list() == [] and make_store(tmp_path).list() == []


def test_an_older_projects_history_json_still_opens(tmp_path: Path) -> None:
    """history.json of earlier versions: undo/redo stacks of whole edit lists."""
    import hashlib

    a, b, c = (validate_edit(edit(frame=f)) for f in (1, 2, 3))
    current = [a, b]
    (tmp_path / "edits.json").write_text(json.dumps(dump_edits(current)))
    blob = json.dumps(current, sort_keys=True, separators=(",", ":")).encode()
    (tmp_path / ".editor").mkdir()
    (tmp_path / ".editor" / "history.json").write_text(
        json.dumps({"digest": hashlib.sha256(blob).hexdigest(), "undo": [[], [a]], "redo": [[a, b, c]]})
    )
    s = make_store(tmp_path)
    assert s.list() == current and s.state()["can_redo"]
    assert s.redo() and [e["frame"] for e in s.list()] == [1.0, 2.0, 3.0]
    assert s.undo() and s.undo() and [e["frame"] for e in s.list()] == [1.0]
    assert s.undo() and s.list() == [] and not s.undo()
    assert not (tmp_path / ".editor" / "history.json").exists()
    assert make_store(tmp_path).redo()
