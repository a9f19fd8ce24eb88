"""Every option of a retargeting, defined once (paper §V; Alg. 2–3, Eq. 11, §V C).

:class:`RetargetParams` is what ``fishmocap retarget`` parses, what
:func:`fishmocap.workflows.retarget_to_file` and
:func:`fishmocap.retarget.twolevel.retarget_motion` take, what the editor's
``project.json`` holds in its ``retarget`` block and what the live loop reads. The names,
defaults, choices, ranges and help texts below are the only definition of them: the CLI
builds its options from them (:func:`option_spec`), the editor and ``project.json``
read and write :meth:`RetargetParams.to_dict` / :meth:`RetargetParams.from_dict`, and
the table in docs/retargeting.md is :func:`markdown_table` and docs/editor.md's
``retarget`` block :func:`editor_json_example` (``python -m fishmocap.retarget.params``
from the repository root rewrites both; a test keeps them current).
"""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Literal

from ..errors import FishmocapError
from .smoothing import KalmanParams

__all__ = [
    "ANGLE_CHOICES",
    "ANGLE_MODES",
    "CLI_OPTIONS",
    "DEFORM_KINDS",
    "FIN_CLAMP_MODES",
    "SMOOTH_MODES",
    "UPRIGHT_MODES",
    "AngleChoice",
    "AngleMode",
    "DeformKind",
    "FinClampMode",
    "OptionSpec",
    "RetargetError",
    "RetargetParams",
    "SmoothMode",
    "markdown_table",
    "option_spec",
]


class RetargetError(FishmocapError, ValueError):
    """Retargeting inputs that do not fit together (bad option, bad override, bad frame)."""


SmoothMode = Literal["kalman", "rts", "none"]
SMOOTH_MODES: tuple[str, ...] = ("kalman", "rts", "none")
#: The segment-angle modes a :class:`~fishmocap.retarget.twolevel.Retargeter` runs.
AngleMode = Literal["absolute", "relative"]
ANGLE_MODES: tuple[str, ...] = ("absolute", "relative")
#: ``angles`` may also be ``"auto"``: :func:`~fishmocap.retarget.twolevel.retarget_motion`
#: then runs the mode that folds, then distorts, the model least on the motion
#: (:func:`~fishmocap.retarget.distortion.pick_angles`).
AngleChoice = Literal["auto", "absolute", "relative"]
ANGLE_CHOICES: tuple[str, ...] = ("auto", *ANGLE_MODES)
FinClampMode = Literal["on_fold", "always"]
FIN_CLAMP_MODES: tuple[str, ...] = ("on_fold", "always")
UprightMode = Literal["mirror", "rotate"]
UPRIGHT_MODES: tuple[str, ...] = ("mirror", "rotate")
#: The MLS variants (ref. [25]; :mod:`~fishmocap.retarget.mls`).
DeformKind = Literal["rigid", "similarity", "affine"]
DEFORM_KINDS: tuple[str, ...] = ("rigid", "similarity", "affine")

#: The options ``fishmocap retarget`` has flags for (``--first-frame`` for ``first_frame``);
#: the others are set through the API or the editor's project.json.
CLI_OPTIONS: tuple[str, ...] = ("interp", "smooth", "deform", "first_frame", "angles", "upright")


def _opt(
    default: object,
    help: str,
    *,
    choices: tuple[str, ...] | None = None,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    optional: bool = False,
    kind: str | None = None,
    unit: str = "",
    cli_default: object = None,
) -> object:
    """A field with its definition in ``metadata`` (read by :func:`option_spec`)."""
    if kind is None:
        if choices is not None:
            kind = "choice"
        elif isinstance(default, KalmanParams):
            kind = "kalman"
        elif isinstance(default, bool):
            kind = "bool"
        else:
            kind = "int" if isinstance(default, int) else "float"
    meta = {
        "help": help,
        "choices": choices,
        "lo": lo,
        "hi": hi,
        "lo_open": lo_open,
        "optional": optional,
        "kind": kind,
        "unit": unit,
        "cli_default": default if cli_default is None else cli_default,
    }
    if kind == "kalman":
        return field(default_factory=KalmanParams, metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class RetargetParams:
    """Every option of a retargeting (recorded in ``Animation.meta``).

    Attributes are documented by their ``help`` (``fields(RetargetParams)[i].metadata``),
    listed with defaults and choices in docs/retargeting.md ("All retarget options").
    Construct with keywords; a bad value raises :class:`RetargetError` naming the option,
    what was expected and what was got. ``replace(**changes)`` gives a checked copy.
    """

    interp: int = _opt(  # type: ignore[assignment]
        5, "interpolated frames between consecutive source frames (§V C; paper: 5; 0 = off)", lo=0, hi=30
    )
    smooth: SmoothMode = _opt(  # type: ignore[assignment]
        "kalman",
        "kalman: causal constant-velocity Kalman filter per motion parameter (§V C); rts: the same "
        "filter and a Rauch-Tung-Striebel backward pass (no lag, offline only); none",
        choices=SMOOTH_MODES,
    )
    deform: DeformKind = _opt(  # type: ignore[assignment]
        "rigid", "the MLS variant of both levels (ref. [25])", choices=DEFORM_KINDS
    )
    first_frame: int | None = _opt(  # type: ignore[assignment]
        None,
        "source frame whose medial-axis length sets init_len (Eq. 11); it must be tracked; "
        "default the first tracked frame",
        lo=0,
        hi=10**9,
        optional=True,
        kind="int",
    )
    angles: AngleChoice = _opt(  # type: ignore[assignment]
        "absolute",
        "absolute: the captured segment angles (paper Alg. 2-3); relative: the model's rest angles "
        "plus their change since the first frame (keeps a curled model's curl); auto: the one that "
        "folds, then distorts, this model least on this motion (the command line's default)",
        choices=ANGLE_CHOICES,
        cli_default="auto",
    )
    upright: UprightMode | None = _opt(  # type: ignore[assignment]
        None,
        "rendered videos: how a picture follows the heading; mirror (default for pictures: belly "
        "kept down, mirrored with a smooth turn when the fish heads the other way) or rotate "
        "(turned with the heading; 3D models always)",
        choices=UPRIGHT_MODES,
        optional=True,
    )
    max_gap: int = _opt(  # type: ignore[assignment]
        15,
        "untracked runs of at most this many source frames are bridged by interpolation; longer "
        "runs hold the last tracked pose",
        lo=0,
        hi=10**9,
    )
    kalman: KalmanParams = _opt(  # type: ignore[assignment]
        KalmanParams(),
        "the filter's noise settings (KalmanParams: position_noise, position_accel, angle_noise, "
        "angle_accel; docs/retargeting.md, smoothing)",
    )
    alpha: float = _opt(  # type: ignore[assignment]
        1.25,
        "MLS weight exponent (ref. [25]: 1; higher keeps each control point's pull more local)",
        lo=0.0,
        hi=10.0,
        lo_open=True,
    )
    fin_margin: float | None = _opt(  # type: ignore[assignment]
        20.0,
        "a fin bone is kept at least this far from its base chord (null: no margin)",
        lo=0.0,
        hi=90.0,
        optional=True,
        unit="degrees",
    )
    fin_limit: float | None = _opt(  # type: ignore[assignment]
        30.0,
        "a fin turns at most this far from its rest angle to its base chord (null: no limit)",
        lo=0.0,
        hi=180.0,
        optional=True,
        unit="degrees",
    )
    fin_clamp: FinClampMode = _opt(  # type: ignore[assignment]
        "on_fold",
        "on_fold: the fin limits only where the captured fin angles leave a folded triangle and "
        "the limits fold less; always: every frame",
        choices=FIN_CLAMP_MODES,
    )
    untangle: bool = _opt(  # type: ignore[assignment]
        True, "2D models: the fold guard (retarget/foldguard.py) untangles triangles MLS turned over"
    )
    straighten: bool = _opt(  # type: ignore[assignment]
        True,
        "2D models, angles absolute, untangle on: a curled model is deformed from a straightened "
        "rest made once (fewer folds per frame)",
    )

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, _checked(f, getattr(self, f.name)))

    # -- conversions ---------------------------------------------------------------------
    def replace(self, **changes: object) -> RetargetParams:
        """A checked copy with ``changes`` (unknown names raise :class:`RetargetError`)."""
        _check_names(changes)
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]

    def to_dict(self) -> dict[str, object]:
        """JSON-ready: ``kalman`` as a dict of its four numbers."""
        d: dict[str, object] = {f.name: getattr(self, f.name) for f in fields(self)}
        d["kalman"] = dataclasses.asdict(self.kalman)
        return d

    @classmethod
    def from_dict(cls, doc: Mapping[str, object]) -> RetargetParams:
        """From :meth:`to_dict`'s form (any subset of the names; the rest default)."""
        if not isinstance(doc, Mapping):
            raise RetargetError(f"retarget options: expected an object, got {type(doc).__name__}")
        _check_names(doc)
        return cls(**doc)  # type: ignore[arg-type]


def _check_names(names: Mapping[str, object]) -> None:
    known = {f.name for f in fields(RetargetParams)}
    unknown = sorted(set(names) - known)
    if unknown:
        raise RetargetError(
            f"retarget options: unknown {', '.join(map(repr, unknown))}; "
            f"expected one of {', '.join(sorted(known))}"
        )


def _range_text(m: Mapping[str, object]) -> str:
    lo, hi = (f"{v:g}" if isinstance(v, float) else str(v) for v in (m["lo"], m["hi"]))
    text = f"({lo}, {hi}]" if m["lo_open"] else f"{lo}..{hi}"
    return text + (f" {m['unit']}" if m["unit"] else "")


def _checked(f: dataclasses.Field[object], v: object) -> object:
    """One option, checked against its metadata (one line naming it, expected and got)."""
    m = f.metadata
    name, kind = f.name, m["kind"]
    if v is None and m["optional"]:
        return None
    if kind == "kalman":
        if isinstance(v, KalmanParams):
            return v
        if not isinstance(v, Mapping):
            raise RetargetError(f"kalman: expected KalmanParams or an object of its numbers, got {v!r}")
        names = sorted(k.name for k in fields(KalmanParams))
        bad = sorted(set(v) - set(names))
        if bad:
            raise RetargetError(
                f"kalman: unknown {', '.join(map(repr, bad))}; expected some of {', '.join(names)}"
            )
        try:
            return KalmanParams(**v)
        except (TypeError, ValueError) as exc:
            raise RetargetError(f"kalman: {exc}") from None
    if kind == "choice":
        if not isinstance(v, str) or v not in m["choices"]:
            opts = ", ".join(repr(c) for c in m["choices"]) + (" or None" if m["optional"] else "")
            raise RetargetError(f"{name}: expected one of {opts}, got {v!r}")
        return v
    if kind == "bool":
        if not isinstance(v, bool):
            raise RetargetError(f"{name}: expected true or false, got {v!r}")
        return v
    lo, hi = m["lo"], m["hi"]
    none = " or None" if m["optional"] else ""
    if kind == "int":
        if isinstance(v, bool) or not isinstance(v, numbers.Integral) or not lo <= v <= hi:
            raise RetargetError(f"{name}: expected a whole number in {_range_text(m)}{none}, got {v!r}")
        return int(v)
    ok = isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)
    if not ok or not (lo < v if m["lo_open"] else lo <= v) or not v <= hi:  # type: ignore[operator]
        raise RetargetError(f"{name}: expected a number in {_range_text(m)}{none}, got {v!r}")
    return float(v)  # type: ignore[arg-type]


# -- what the CLI, the docs and the editor read ----------------------------------------
@dataclass(frozen=True)
class OptionSpec:
    """One option as a command line or a form shows it."""

    name: str
    flag: str
    default: object
    choices: tuple[str, ...] | None
    lo: float | None
    hi: float | None
    kind: str  # "int", "float", "bool", "choice", "kalman"
    optional: bool
    help: str
    cli_default: object  # the command line's default (``default`` unless it says otherwise)


def option_spec(name: str) -> OptionSpec:
    """The definition of option ``name`` (for argparse, forms and docs)."""
    f = next((f for f in fields(RetargetParams) if f.name == name), None)
    if f is None:
        raise RetargetError(f"retarget options: unknown {name!r}")
    m = f.metadata
    default = KalmanParams() if m["kind"] == "kalman" else f.default
    kind = m["kind"]
    help_ = m["help"]
    return OptionSpec(
        name=name,
        flag="--" + name.replace("_", "-"),
        default=default,
        choices=m["choices"],
        lo=m["lo"],
        hi=m["hi"],
        kind=kind,
        optional=m["optional"],
        help=help_,
        cli_default=KalmanParams() if kind == "kalman" else m["cli_default"],
    )


def _md_value(v: object) -> str:
    if v is None:
        return "`null`"
    if isinstance(v, bool):
        return f"`{str(v).lower()}`"
    if isinstance(v, KalmanParams):
        return ", ".join(f"`{k}` {val:g}" for k, val in dataclasses.asdict(v).items())
    if isinstance(v, str):
        return f"`{v}`"
    return f"`{v:g}`" if isinstance(v, float) else f"`{v}`"


def markdown_table() -> str:
    """The docs' table of every option: name (CLI flag), default, choices or range, meaning."""
    rows = [
        "| option (`fishmocap retarget` flag) | default | choices / range | what it does |",
        "|---|---|---|---|",
    ]
    for f in fields(RetargetParams):
        s = option_spec(f.name)
        name = f"`{s.name}`" + (f" (`{s.flag}`)" if s.name in CLI_OPTIONS else "")
        if s.choices is not None:
            allowed = ", ".join(f"`{c}`" for c in s.choices) + (", `null`" if s.optional else "")
        elif s.kind in ("int", "float"):
            allowed = _range_text(f.metadata) + (", `null`" if s.optional else "")
        elif s.kind == "bool":
            allowed = "`true`, `false`"
        else:
            allowed = "numbers >= 0"
        default = _md_value(s.default)
        if s.name in CLI_OPTIONS and s.cli_default != s.default:
            default += f" (command line: {_md_value(s.cli_default)})"
        rows.append(f"| {name} | {default} | {allowed} | {s.help} |")
    return "\n".join(rows) + "\n"


def editor_json_example() -> str:
    """project.json's ``retarget`` block with every default (docs/editor.md)."""
    doc = {**RetargetParams().to_dict(), "background": "white"}
    return json.dumps(doc, indent=1) + "\n"


#: Generated blocks of the docs: (file, marker, generator). ``python -m
#: fishmocap.retarget.params`` rewrites them; tests/retarget/test_params.py checks them.
DOC_BLOCKS: tuple[tuple[str, str, Callable[[], str]], ...] = (
    ("docs/retargeting.md", "retarget-options", markdown_table),
    ("docs/editor.md", "project-retarget-json", lambda: "```json\n" + editor_json_example() + "```\n"),
)


def doc_block(text: str, marker: str) -> tuple[int, int]:
    """The span of the generated block between ``<!-- MARKER -->`` and ``<!-- /MARKER -->``."""
    begin, end = f"<!-- {marker} -->\n", f"<!-- /{marker} -->"
    a, b = text.find(begin), text.find(end)
    if a < 0 or b < a:
        raise RetargetError(f"docs: no {begin.strip()} … {end} block")
    return a + len(begin), b


def write_docs(root: Path) -> list[Path]:
    """Rewrite the generated blocks under ``root`` (the repository); returns those changed."""
    changed = []
    for rel, marker, make in DOC_BLOCKS:
        path = root / rel
        text = path.read_text(encoding="utf-8")
        a, b = doc_block(text, marker)
        new = text[:a] + make() + text[b:]
        if new != text:
            path.write_text(new, encoding="utf-8")
            changed.append(path)
    return changed


if __name__ == "__main__":  # from the repository root: regenerate the docs' option blocks
    for changed in write_docs(Path.cwd()):
        print(f"rewrote {changed}")
