"""The editor's persistent state: the edit list with undo/redo, and the session.

Everything is written atomically (:mod:`fishmocap._atomic`) the moment it changes, so
closing the tab or killing the server (even ``kill -9``) never loses a saved edit.

Files in the project folder
---------------------------
``edits.json``
    The edits themselves, in the format of :mod:`fishmocap.retarget.edits` (the same
    file ``fishmocap retarget --edits`` reads). It is the truth: it is written first.
``.editor/history.json``
    The undo and redo stacks (each entry a whole earlier edit list) and the digest of the
    edit list they belong to. When ``edits.json`` was changed by something else the
    digest no longer matches and the history is dropped rather than trusted.
``.editor/session.json``
    Where the user was: current frame, model, span, view options.
"""

from __future__ import annotations

import copy
import hashlib
import json
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .._atomic import write_text_atomic
from ..errors import FormatError

#: Undo levels kept (each level is a copy of the edit list; edits are small).
MAX_HISTORY = 200

EditDict = dict[str, Any]
Validator = Callable[[Any], EditDict]


def _digest(edits: list[EditDict]) -> str:
    blob = json.dumps(edits, sort_keys=True, separators=(",", ":")).encode()
    return hashlib.sha256(blob).hexdigest()


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise FormatError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None


class EditStore:
    """A list of edits with undo/redo, saved atomically after every change.

    Parameters
    ----------
    edits_path : path of ``edits.json``.
    history_path : path of the undo/redo file.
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
        self.history_path = Path(history_path)
        self._validate = validate
        self._dump = dump
        self._load = load or _default_load
        self._lock = threading.RLock()
        self._edits: list[EditDict] = []
        self._undo: list[list[EditDict]] = []
        self._redo: list[list[EditDict]] = []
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
            self._edits = edits
        if self.history_path.exists():
            try:
                hist = _read_json(self.history_path)
                if hist.get("digest") == _digest(self._edits):
                    self._undo = [list(map(self._validate, s)) for s in hist.get("undo", [])]
                    self._redo = [list(map(self._validate, s)) for s in hist.get("redo", [])]
            except (FormatError, ValueError, TypeError, KeyError, AttributeError):
                # A damaged history only costs the undo stack, never the edits.
                self._undo, self._redo = [], []

    def _write(self) -> None:
        text = json.dumps(self._dump(self._edits), indent=1)
        write_text_atomic(self.edits_path, text + "\n")  # the truth goes first
        self.history_path.parent.mkdir(parents=True, exist_ok=True)
        hist = {"digest": _digest(self._edits), "undo": self._undo, "redo": self._redo}
        write_text_atomic(self.history_path, json.dumps(hist, separators=(",", ":")))

    def _commit(self, new: list[EditDict]) -> None:
        self._undo.append(self._edits)
        del self._undo[:-MAX_HISTORY]
        self._redo.clear()
        self._edits = new
        self.version += 1
        self._write()

    # -- queries -------------------------------------------------------------------
    def list(self) -> list[EditDict]:
        """A deep copy of the current edits, in order (index = the edit's id)."""
        with self._lock:
            return copy.deepcopy(self._edits)

    def state(self) -> dict[str, Any]:
        """What the API returns after every operation."""
        with self._lock:
            return {
                "edits": [dict(e, id=i) for i, e in enumerate(copy.deepcopy(self._edits))],
                "can_undo": bool(self._undo),
                "can_redo": bool(self._redo),
                "version": self.version,
            }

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
        with self._lock:
            new = list(self._edits)
            for i, e in enumerate(new):
                if _same_key(e, edit):
                    new[i] = edit
                    self._commit(new)
                    return i
            new.append(edit)
            self._commit(new)
            return len(new) - 1

    def update(self, edit_id: int, raw: Any) -> None:
        """Replace edit ``edit_id`` by ``raw`` merged over it (validated)."""
        with self._lock:
            i = self._index(edit_id)
            if not isinstance(raw, dict):
                raise ValueError(f"edit update: expected a JSON object, got {type(raw).__name__}")
            merged = dict(self._edits[i])
            merged.update({k: v for k, v in raw.items() if k != "id"})
            edit = self._validate(merged)
            new = list(self._edits)
            new[i] = edit
            self._commit(new)

    def delete(self, edit_id: int) -> None:
        with self._lock:
            i = self._index(edit_id)
            self._commit(self._edits[:i] + self._edits[i + 1 :])

    def clear(self) -> None:
        with self._lock:
            if self._edits:
                self._commit([])

    def undo(self) -> bool:
        """Go back one change; False when there is nothing to undo."""
        with self._lock:
            if not self._undo:
                return False
            self._redo.append(self._edits)
            self._edits = self._undo.pop()
            self.version += 1
            self._write()
            return True

    def redo(self) -> bool:
        with self._lock:
            if not self._redo:
                return False
            self._undo.append(self._edits)
            self._edits = self._redo.pop()
            self.version += 1
            self._write()
            return True


def _default_load(doc: Any) -> list[Any]:
    if isinstance(doc, list):
        return doc
    if isinstance(doc, dict) and isinstance(doc.get("edits"), list):
        return doc["edits"]
    raise FormatError("edits file: expected a list of edits or {'edits': [...]}")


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
