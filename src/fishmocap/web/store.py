"""The editor's persistent state: the edit list with undo/redo, and the session.

Everything is written the moment it changes, so closing the tab or killing the server
(even ``kill -9``) never loses a saved edit, nor the undo history.

Files in the project folder
---------------------------
``edits.json``
    The edits themselves, in the format of :mod:`fishmocap.retarget.edits` (the same
    file ``fishmocap retarget --edits`` reads), written atomically. It is the truth.
``.editor/history.log``
    The undo/redo history as an append-only log of operations, one JSON object a line:
    a ``base`` line (the edit list the log starts from), then one line per change —
    ``do`` (with the change: an edit inserted, replaced or deleted, and what it replaced),
    ``undo`` or ``redo`` — each with the digest of the edit list after it. A change costs
    one short appended line whatever the number of edits or undo levels. The line is
    appended *before* ``edits.json`` is replaced, so a ``kill -9`` between the two
    leaves a log one step ahead, which the next start recognises (the edits' digest is
    the one before the last line) and trims; when ``edits.json`` was changed by
    something else the digest matches neither and the history is dropped rather than
    trusted. The log is compacted (rewritten atomically, only the kept undo/redo levels)
    when it grows past :data:`COMPACT_LINES` lines. A ``history.json`` of older versions
    (whole copies of the edit list) is read once and turned into the log.
``.editor/session.json``
    Where the user was: current frame, model, span, view options.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .._atomic import write_text_atomic
from ..errors import FormatError

#: Undo levels kept.
MAX_HISTORY = 1000
#: Log lines beyond which the log is rewritten with only the kept levels.
COMPACT_LINES = 3 * MAX_HISTORY

EditDict = dict[str, Any]
Validator = Callable[[Any], EditDict]
#: One change: ``{"i": index, "old": edit or None, "new": edit or None}`` — old None is an
#: insert, new None a delete; or ``{"set": [...], "was": [...]}`` for a whole new list.
Change = dict[str, Any]


class _Edits(list):  # type: ignore[type-arg]
    """The edit list, with each edit's JSON text kept beside it.

    Writing ``edits.json`` and its digest then costs a join of ready strings, not an
    encoding of every edit: constant work per change in Python, whatever the list's length.
    """

    def __init__(self, items: Any = ()) -> None:
        super().__init__(items)
        self.texts = [json.dumps(e) for e in self]

    def copy(self) -> _Edits:  # type: ignore[override]
        new = _Edits()
        list.extend(new, self)
        new.texts = list(self.texts)
        return new

    def insert(self, i: Any, e: Any) -> None:
        super().insert(i, e)
        self.texts.insert(i, json.dumps(e))

    def __setitem__(self, i: Any, e: Any) -> None:
        super().__setitem__(i, e)
        if isinstance(i, slice):
            self.texts = [json.dumps(x) for x in self]
        else:
            self.texts[i] = json.dumps(e)

    def __delitem__(self, i: Any) -> None:
        super().__delitem__(i)
        del self.texts[i]

    def body(self) -> str:
        """The edits as a JSON array, one edit a line."""
        return "[\n  " + ",\n  ".join(self.texts) + "\n]" if self.texts else "[]"


def _digest(edits: list[EditDict]) -> str:
    """The digest of an edit list (of its JSON text, so cheap for an :class:`_Edits`)."""
    e = edits if isinstance(edits, _Edits) else _Edits(edits)
    return hashlib.sha256("\n".join(e.texts).encode()).hexdigest()


def _legacy_digest(edits: list[EditDict]) -> str:
    """The digest older versions kept in ``history.json``."""
    blob = json.dumps(edits, sort_keys=True, separators=(",", ":")).encode()
    return hashlib.sha256(blob).hexdigest()


def _copy(obj: Any) -> Any:
    """A deep copy of JSON data (the C encoder and decoder: ~10x copy.deepcopy's speed)."""
    return json.loads(json.dumps(obj))


def _dumps(doc: Any, edits: _Edits) -> str:
    """The edits document (``dump``'s output for ``edits``) as JSON, one edit a line."""
    if isinstance(doc, dict) and list(doc)[-1:] == ["edits"] and doc["edits"] is edits:
        head = json.dumps({k: v for k, v in doc.items() if k != "edits"})[:-1]
        sep = ", " if len(doc) > 1 else ""
        return f'{head}{sep}"edits": {edits.body()}}}\n'
    return json.dumps(doc) + "\n"


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise FormatError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None


def _apply(edits: list[EditDict], change: Change, *, inverse: bool = False) -> None:
    """Apply ``change`` (or undo it) to ``edits`` in place."""
    if "set" in change:
        edits[:] = _copy(change["was"] if inverse else change["set"])
        return
    i, old, new = change["i"], change["old"], change["new"]
    if inverse:
        old, new = new, old
    if old is None:
        edits.insert(i, _copy(new))
    elif new is None:
        del edits[i]
    else:
        edits[i] = _copy(new)


class EditStore:
    """A list of edits with undo/redo, saved after every change.

    Parameters
    ----------
    edits_path : path of ``edits.json``.
    history_path : path of the undo/redo log (``.editor/history.log``). A path ending
        ``.json`` (the file of older versions) stands for the ``.log`` beside it.
    validate : turns one raw JSON object into a normalised edit dict, raising
        ``ValueError`` (or :class:`FormatError`) with a one-line message when it is not
        a valid edit. Every edit that enters the store passes through it.
    dump : turns the edit list into the JSON document written to ``edits.json``.
    load : turns that JSON document back into a list of raw edit objects.
    """

    def __init__(
        self,
        edits_path: Path,
        history_path: Path,
        *,
        validate: Validator,
        dump: Callable[[list[EditDict]], Any] = lambda edits: {"version": 1, "edits": edits},
        load: Callable[[Any], list[Any]] | None = None,
    ) -> None:
        self.edits_path = Path(edits_path)
        hp = Path(history_path)
        self.history_path = hp.with_suffix(".log") if hp.suffix == ".json" else hp
        self.legacy_history_path = self.history_path.with_suffix(".json")
        self._validate = validate
        self._dump = dump
        self._load = load or _default_load
        self._lock = threading.RLock()
        self._edits = _Edits()
        self._undo: list[Change] = []
        self._redo: list[Change] = []
        self._log_lines = 0
        #: Bumped on every change; caches key on it.
        self.version = 0
        self._read()

    # -- persistence ---------------------------------------------------------------
    def _read(self) -> None:
        if self.edits_path.exists():
            raw = self._load(_read_json(self.edits_path))
            edits = []
            for i, item in enumerate(raw):
                try:
                    edits.append(self._validate(item))
                except (ValueError, TypeError, KeyError) as exc:
                    raise FormatError(f"{self.edits_path}: edit {i}: {exc}") from None
            self._edits = _Edits(edits)
        truth = _digest(self._edits)
        try:
            if self.history_path.exists():
                ok = self._replay(truth)
            elif self.legacy_history_path.exists():
                ok = self._read_legacy(truth)
            else:
                ok = False
        except (FormatError, ValueError, TypeError, KeyError, IndexError, AttributeError, OSError):
            ok = False  # a damaged history only costs the undo stack, never the edits
        if not ok:
            self._undo, self._redo = [], []
        if not ok or self._log_lines > COMPACT_LINES or self.legacy_history_path.exists():
            with contextlib.suppress(OSError):  # a read-only project still opens
                self._compact()
                self.legacy_history_path.unlink(missing_ok=True)

    def _replay(self, truth: str) -> bool:
        """Rebuild the stacks from the log; True when it ends at the edits on disk."""
        lines = self.history_path.read_bytes().split(b"\n")
        entries = []
        for n, line in enumerate(lines):
            if not line.strip():
                continue
            try:
                entries.append(json.loads(line))
            except json.JSONDecodeError:
                if n >= len(lines) - 2:
                    break  # the last line, half-written when the process was killed
                raise
        if not entries or entries[0].get("op") != "base":
            return False
        for kept in (entries, entries[:-1]):
            # the whole log; or, killed between the log line and edits.json, all but the
            # last line (the edits on disk are one step behind the log)
            if not kept or kept[-1]["after"] != truth:
                continue
            edits, undo, redo = self._run(kept)
            if _digest(edits) != truth:
                return False  # a log that does not replay to what it says
            self._edits, self._undo, self._redo = edits, undo[-MAX_HISTORY:], redo
            self._log_lines = len(kept)
            if kept is not entries:
                self._compact()
            return True
        return False  # edits.json was changed by something else

    def _run(self, entries: list[dict[str, Any]]) -> tuple[_Edits, list[Change], list[Change]]:
        edits = _Edits(self._validate(e) for e in entries[0]["edits"])
        undo: list[Change] = []
        redo: list[Change] = []
        for e in entries[1:]:
            op = e["op"]
            if op == "do":
                change = self._clean_change(e["change"])
                _apply(edits, change)
                undo.append(change)
                redo.clear()
            elif op == "undo":
                change = undo.pop()
                _apply(edits, change, inverse=True)
                redo.append(change)
            elif op == "redo":
                change = redo.pop()
                _apply(edits, change)
                undo.append(change)
            else:
                raise ValueError(f"unknown history operation {op!r}")
        return edits, undo, redo

    def _read_legacy(self, truth: str) -> bool:
        """An older version's ``history.json`` (whole edit lists) → changes."""
        hist = _read_json(self.legacy_history_path)
        if hist.get("digest") != _legacy_digest(self._edits):
            return False
        undo_lists = [list(map(self._validate, s)) for s in hist.get("undo", [])]
        redo_lists = [list(map(self._validate, s)) for s in hist.get("redo", [])]
        # undo[k] is the list before change k+1; the top of undo is the state before now
        undo: list[Change] = []
        chain = [*undo_lists, self._edits]
        for a, b in zip(chain, chain[1:], strict=False):
            undo.append({"set": b, "was": a})
        upcoming: list[Change] = []  # the next redo first
        after: list[EditDict] = self._edits
        for r in reversed(redo_lists):  # redo_lists[-1] is the next state to redo
            upcoming.append({"set": r, "was": after})
            after = r
        redo = upcoming[::-1]  # a stack: pop() gives the next redo
        self._undo, self._redo = undo[-MAX_HISTORY:], redo
        return True

    def _clean_change(self, change: Any) -> Change:
        if "set" in change:
            return {
                "set": [self._validate(e) for e in change["set"]],
                "was": [self._validate(e) for e in change["was"]],
            }
        i = int(change["i"])
        old = None if change["old"] is None else self._validate(change["old"])
        new = None if change["new"] is None else self._validate(change["new"])
        return {"i": i, "old": old, "new": new}

    def _compact(self) -> None:
        """Rewrite the log as a base and only the kept undo/redo levels (atomically)."""
        edits = self._edits.copy()
        for change in reversed(self._undo):
            _apply(edits, change, inverse=True)
        total = 1 + len(self._undo) + 2 * len(self._redo)

        def after(n: int) -> str | None:
            # replay checks only the last two digests: skip hashing every level
            return _digest(edits) if n >= total - 2 else None

        lines: list[dict[str, Any]] = [{"op": "base", "edits": list(edits), "after": after(0)}]
        for change in self._undo:
            _apply(edits, change)
            lines.append({"op": "do", "change": change, "after": after(len(lines))})
        for change in reversed(self._redo):  # the next redo first: do them, then undo them
            _apply(edits, change)
            lines.append({"op": "do", "change": change, "after": after(len(lines))})
        for change in self._redo:
            _apply(edits, change, inverse=True)
            lines.append({"op": "undo", "after": after(len(lines))})
        self.history_path.parent.mkdir(parents=True, exist_ok=True)
        text = "".join(json.dumps(e, separators=(",", ":")) + "\n" for e in lines)
        write_text_atomic(self.history_path, text)
        self._log_lines = len(lines)

    def _save(self, entry: dict[str, Any], rollback: Callable[[], None]) -> None:
        """Append ``entry`` to the log, then write ``edits.json``; on failure undo both."""
        entry["after"] = _digest(self._edits)
        self.history_path.parent.mkdir(parents=True, exist_ok=True)
        if not self.history_path.exists() or self._log_lines == 0:
            # (re)start the log from the state before this change
            rollback()
            self._compact()
            self._redo_entry(entry)
        line = (json.dumps(entry, separators=(",", ":")) + "\n").encode()
        with open(self.history_path, "ab") as f:
            size = f.tell()
            try:
                f.write(line)
                f.flush()
                write_text_atomic(self.edits_path, _dumps(self._dump(self._edits), self._edits))
            except BaseException:
                with contextlib.suppress(OSError):
                    f.truncate(size)
                rollback()
                raise
        self._log_lines += 1
        self.version += 1
        if self._log_lines > COMPACT_LINES:
            with contextlib.suppress(OSError):
                self._compact()

    def _redo_entry(self, entry: dict[str, Any]) -> None:
        """Re-apply the operation ``entry`` describes after a rollback (the log restart)."""
        op = entry["op"]
        if op == "do":
            _apply(self._edits, entry["change"])
            self._undo.append(entry["change"])
            del self._undo[:-MAX_HISTORY]
            self._redo.clear()
        elif op == "undo":
            change = self._undo.pop()
            _apply(self._edits, change, inverse=True)
            self._redo.append(change)
        else:
            change = self._redo.pop()
            _apply(self._edits, change)
            self._undo.append(change)

    def _commit(self, change: Change) -> None:
        state = (self._edits.copy(), list(self._undo), list(self._redo))

        def rollback() -> None:
            self._edits, self._undo, self._redo = state[0].copy(), list(state[1]), list(state[2])

        entry = {"op": "do", "change": change}
        self._redo_entry(entry)
        self._save(entry, rollback)

    # -- queries -------------------------------------------------------------------
    def list(self) -> list[EditDict]:
        """A deep copy of the current edits, in order (index = the edit's id)."""
        with self._lock:
            return json.loads(self._edits.body())

    def state(self) -> dict[str, Any]:
        """What the API returns after every operation."""
        with self._lock:
            return {
                "edits": [dict(e, id=i) for i, e in enumerate(json.loads(self._edits.body()))],
                "can_undo": bool(self._undo),
                "can_redo": bool(self._redo),
                "version": self.version,
            }

    def state_json(self, **extra: Any) -> bytes:
        """:meth:`state` (plus ``extra`` keys) as JSON bytes, joined from the edits' cached
        text: the API's reply costs no re-encoding of every edit."""
        with self._lock:
            items = ",".join(f'{t[:-1]}, "id": {i}}}' for i, t in enumerate(self._edits.texts))
            tail = {
                "can_undo": bool(self._undo),
                "can_redo": bool(self._redo),
                "version": self.version,
                **extra,
            }
            return f'{{"edits": [{items}], {json.dumps(tail)[1:]}'.encode()

    # -- operations ----------------------------------------------------------------
    def _index(self, edit_id: int) -> int:
        if not 0 <= edit_id < len(self._edits):
            raise KeyError(f"no edit with id {edit_id} (there are {len(self._edits)})")
        return edit_id

    def add(self, raw: Any) -> int:
        """Validate and append an edit; an edit of the same point at the same frame and
        in the same space replaces the old one (dragging a point again refines its key).
        Returns the edit's id."""
        edit = self._validate(raw)
        key = _key(edit)
        with self._lock:
            for i, e in enumerate(self._edits):
                if _key(e) == key:
                    self._commit({"i": i, "old": e, "new": edit})
                    return i
            self._commit({"i": len(self._edits), "old": None, "new": edit})
            return len(self._edits) - 1

    def update(self, edit_id: int, raw: Any) -> None:
        """Replace edit ``edit_id`` by ``raw`` merged over it (validated)."""
        with self._lock:
            i = self._index(edit_id)
            if not isinstance(raw, dict):
                raise ValueError(f"edit update: expected a JSON object, got {type(raw).__name__}")
            merged = dict(self._edits[i])
            merged.update({k: v for k, v in raw.items() if k != "id"})
            edit = self._validate(merged)
            self._commit({"i": i, "old": self._edits[i], "new": edit})

    def delete(self, edit_id: int) -> None:
        with self._lock:
            i = self._index(edit_id)
            self._commit({"i": i, "old": self._edits[i], "new": None})

    def clear(self) -> None:
        with self._lock:
            if self._edits:
                self._commit({"set": [], "was": _copy(list(self._edits))})

    def _step(self, op: str) -> bool:
        with self._lock:
            if not (self._undo if op == "undo" else self._redo):
                return False
            state = (self._edits.copy(), list(self._undo), list(self._redo))

            def rollback() -> None:
                self._edits, self._undo, self._redo = state[0].copy(), list(state[1]), list(state[2])

            entry = {"op": op}
            self._redo_entry(entry)
            self._save(entry, rollback)
            return True

    def undo(self) -> bool:
        """Go back one change; False when there is nothing to undo."""
        return self._step("undo")

    def redo(self) -> bool:
        return self._step("redo")


def _default_load(doc: Any) -> list[Any]:
    if isinstance(doc, list):
        return doc
    if isinstance(doc, dict) and isinstance(doc.get("edits"), list):
        return doc["edits"]
    raise FormatError("edits file: expected a list of edits or {'edits': [...]}")


def _key(e: EditDict) -> tuple[Any, Any, Any]:
    return (e.get("frame"), e.get("point"), e.get("space"))


def _same_key(a: EditDict, b: EditDict) -> bool:
    keys = ("frame", "point", "space")
    return all(a.get(k) == b.get(k) for k in keys)


class SessionStore:
    """The user's place in the project (frame, model, span, view), saved atomically."""

    DEFAULTS: dict[str, Any] = {"frame": 0, "model": None, "span": 5, "overlay": True}

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._lock = threading.Lock()
        self._data = dict(self.DEFAULTS)
        if self.path.exists():
            try:
                doc = _read_json(self.path)
                if isinstance(doc, dict):
                    self._data.update({k: doc[k] for k in self.DEFAULTS if k in doc})
            except FormatError:
                pass  # a damaged session only costs the user's place, start afresh

    def get(self) -> dict[str, Any]:
        with self._lock:
            return dict(self._data)

    def update(self, changes: Any) -> dict[str, Any]:
        """Merge known keys of ``changes`` (checked), save, and return the session."""
        if not isinstance(changes, dict):
            raise ValueError(f"session: expected a JSON object, got {type(changes).__name__}")
        unknown = sorted(set(changes) - set(self.DEFAULTS))
        if unknown:
            raise ValueError(f"session: unknown keys {unknown}; expected {sorted(self.DEFAULTS)}")
        clean: dict[str, Any] = {}
        for key, value in changes.items():
            if key in ("frame", "span"):
                if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                    raise ValueError(f"session.{key}: expected an integer >= 0, got {value!r}")
            elif key == "model":
                if value is not None and not isinstance(value, str):
                    raise ValueError(f"session.model: expected a model name, got {value!r}")
            elif key == "overlay" and not isinstance(value, bool):
                raise ValueError(f"session.overlay: expected true or false, got {value!r}")
            clean[key] = value
        with self._lock:
            self._data.update(clean)
            self.path.parent.mkdir(parents=True, exist_ok=True)
            write_text_atomic(self.path, json.dumps(self._data))
            return dict(self._data)
