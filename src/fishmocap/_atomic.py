"""Atomic output: write to a temp file beside the target, then rename over it.

Also the checks every command makes on its outputs before any work
(:func:`check_outputs`): no output is one of the inputs, no two outputs are one file, and
every output folder can be written. Temporary files a killed process left behind
(``.NAME.XXXX.partEXT``, older than :data:`STALE_PART_SECONDS`) are removed the next time
``NAME`` is written.
"""

from __future__ import annotations

import contextlib
import errno
import glob
import os
import re
import tempfile
import time
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path

from .errors import FishmocapError

PathLike = str | os.PathLike[str]

#: A temporary ``.part`` file untouched this long is a leftover of a killed process
#: (a live writer touches its file with every frame it encodes).
STALE_PART_SECONDS = 15 * 60

_UMASK = os.umask(0)  # read once at import (os.umask can only be read by setting it)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], *, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; rename it to ``path`` on success.

    On any exception the temporary file is removed and ``path`` is left untouched, so a
    crash never leaves a half-written output behind. The suffix defaults to the target's
    (encoders pick the container from it).
    """
    target = Path(path)
    if not target.parent.exists():
        raise FileNotFoundError(f"output folder does not exist: {target.parent}")
    sfx = suffix if suffix is not None else "".join(target.suffixes[-1:])
    remove_stale_parts(target)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=f".part{sfx}", dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    os.chmod(tmp_path, 0o666 & ~_UMASK)  # mkstemp makes 0600; outputs get the usual mode
    try:
        yield tmp_path
        os.replace(tmp_path, target)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        if isinstance(exc, OSError) and (exc.filename is None or str(exc.filename).startswith(str(tmp_path))):
            with contextlib.suppress(AttributeError, TypeError):
                exc.filename = os.fspath(target)  # name the output, not its temporary file
        raise


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    write_bytes_atomic(path, text.encode("utf-8"))


def remove_stale_parts(target: PathLike, *, older_than: float = STALE_PART_SECONDS) -> list[Path]:
    """Remove ``target``'s temporary files (``.NAME.*.part*``) not modified for ``older_than`` s.

    Returns the removed paths. A ``kill -9`` during a write leaves such a file; one still
    being written (another process on the same output) is recent and kept.
    """
    t = Path(target)
    removed = []
    now = time.time()
    for name in glob.glob(glob.escape(f"{t.parent}{os.sep}.{t.name}.") + "*.part*"):
        p = Path(name)
        with contextlib.suppress(OSError):
            if now - p.stat().st_mtime > older_than and p.is_file():
                p.unlink()
                removed.append(p)
    return removed


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except (OSError, ValueError):
        return os.path.realpath(a) == os.path.realpath(b)


def os_error_message(exc: OSError, what: str | None = None) -> str:
    """One line for an OS error: ``WHAT: the file system is read-only (errno 30)``."""
    plain = {
        errno.EROFS: "the file system is read-only",
        errno.ENOSPC: "no space left on the device (the disk is full)",
        errno.EDQUOT: "the disk quota is exceeded",
        errno.EACCES: "permission denied",
        errno.EPERM: "operation not permitted",
        errno.ENAMETOOLONG: "the file name is too long",
    }
    reason = plain.get(exc.errno or -1) or exc.strerror or str(exc) or type(exc).__name__
    name = exc.filename if exc.filename is not None else what
    if name is not None:  # name the output, not its temporary file (.NAME.XXXX.partEXT)
        name = os.fsdecode(name)
        m = re.fullmatch(r"\.(.+)\.[^./]+\.part[^/]*", os.path.basename(name))
        if m:
            name = os.path.join(os.path.dirname(name), m.group(1))
    where = f"{name}: " if name is not None else ""
    code = f" (errno {exc.errno})" if exc.errno else ""
    return f"{where}{reason}{code}".splitlines()[0]


def check_outputs(
    outputs: Mapping[str, PathLike | None],
    inputs: Mapping[str, PathLike | Iterable[PathLike] | None] = {},  # noqa: B006 (read only)
) -> None:
    """Refuse, before any work, outputs that would destroy an input or cannot be written.

    Parameters
    ----------
    outputs : ``{what: path}`` of the files the command will write (None: not written).
        A path that is an existing folder stands for the files written inside it.
    inputs : ``{what: path or paths}`` the command reads (None: not used).

    Raises
    ------
    FishmocapError
        An output is an input (the same file after links, ``os.path.samefile``), two
        outputs are the same file, or an output's folder is missing or not writable.
    """
    ins: list[tuple[str, Path]] = []
    for what, value in inputs.items():
        if value is None or isinstance(value, int):
            continue
        values = [value] if isinstance(value, (str, os.PathLike)) else list(value)
        ins.extend((what, Path(v)) for v in values if v is not None)
    seen: list[tuple[str, Path]] = []
    for what, value in outputs.items():
        if value is None:
            continue
        out = Path(value)
        for in_what, inp in ins:
            if inp.exists() and out.exists() and _same_file(out, inp):
                raise FishmocapError(
                    f"{what} {os.fsdecode(out)!r} is the {in_what} {os.fsdecode(inp)!r}: "
                    "writing it would destroy the input; choose another output name"
                )
        for other_what, other in seen:
            if os.path.realpath(out) == os.path.realpath(other) or (
                out.exists() and other.exists() and _same_file(out, other)
            ):
                raise FishmocapError(f"{what} and {other_what} are the same file {os.fsdecode(out)!r}")
        seen.append((what, out))
        folder = out if out.is_dir() else (out.parent if str(out.parent) else Path("."))
        if not folder.is_dir():
            raise FishmocapError(
                f"{what} {os.fsdecode(out)!r}: output folder {os.fsdecode(folder)!r} does not exist"
            )
        try:  # the only sure test (a read-only mount, ACLs, quotas): make a file there
            fd, probe = tempfile.mkstemp(prefix=".fishmocap-write-test.", dir=folder)
            os.close(fd)
            os.unlink(probe)
        except OSError as exc:
            exc.filename = None
            raise FishmocapError(
                f"{what} {os.fsdecode(out)!r}: cannot write in {os.fsdecode(folder)!r}: "
                f"{os_error_message(exc)}"
            ) from None
