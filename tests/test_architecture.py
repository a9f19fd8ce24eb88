"""Issue 17's structural rules, checked on the source with ``ast`` (nothing is imported).

(a) no module over ``MAX_LINES`` lines; (b) no function with more than ``MAX_POSITIONAL``
positional parameters (``self``/``cls`` and keyword-only ones do not count; numba
kernels count like any function); (c) no import of ``fishmocap.*`` inside a function
unless a ``# late: <why>`` comment is on its line or heads the block of imports it sits
in; (d) no import circle among the package's modules (the graph of the module-level
imports that run, i.e. not under ``if TYPE_CHECKING:``, plus the late imports that give
no reason); (e) the floors of docs/ARCHITECTURE.md: data types ← stages ←
io/render/science ← cli/live/web, no import (module-level or late) running up a floor,
except the few in ``UPWARD`` that say why.

Each failure lists every violation as ``path:line: what``.
"""

from __future__ import annotations

import ast
import functools
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PKG = SRC / "fishmocap"

MAX_LINES = 800
MAX_POSITIONAL = 10

#: Floors, lowest first: a module may import its own floor and those below (e).
LAYERS: tuple[tuple[str, frozenset[str]], ...] = (
    ("data types", frozenset({"fishmocap", "motion", "model", "animation", "errors", "_atomic",
                              "_jit", "geometry"})),
    ("stages", frozenset({"capture", "target", "retarget", "synth"})),
    ("io/render/science", frozenset({"io", "render", "science"})),
    ("cli/live/web", frozenset({"cli", "__main__", "live", "web", "batch", "workflows"})),
)

#: Imports that run up a floor on purpose, each late and with its reason (e).
UPWARD: dict[tuple[str, str], str] = {
    ("fishmocap.motion", "fishmocap.science.export"):
        "Motion.to_movement / Motion.from_movement, the documented shortcuts to science.export",
    ("fishmocap._jit", "fishmocap.capture.features"): "warm_up compiles the stages' kernels",
    ("fishmocap._jit", "fishmocap.capture.segment"): "warm_up compiles the stages' kernels",
    ("fishmocap._jit", "fishmocap.capture.pipeline"): "warm_up compiles the stages' kernels",
    ("fishmocap._jit", "fishmocap.retarget.mls"): "warm_up compiles the stages' kernels",
    ("fishmocap._jit", "fishmocap.retarget.twolevel"): "warm_up compiles the stages' kernels",
    ("fishmocap._jit", "fishmocap.retarget.foldguard"): "warm_up compiles the stages' kernels",
    ("fishmocap._jit", "fishmocap.synth"): "warm_up runs the kernels on a generated clip",
}

@dataclass(frozen=True)
class Violation:
    path: str  # relative to src/fishmocap
    line: int
    what: str

    def __str__(self) -> str:
        return f"src/fishmocap/{self.path}:{self.line}: {self.what}"


@dataclass(frozen=True)
class Import:
    source: str  # importing module, dotted
    target: str  # imported module of ours, dotted
    path: str
    line: int
    late: bool  # inside a function
    reason: str | None  # the ``# late:`` comment, if any
    typing_only: bool = False  # under ``if TYPE_CHECKING:`` (never run: no circle)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


@functools.cache
def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PKG.rglob("*.py"))}


@functools.cache
def _source(path: Path) -> tuple[ast.Module, list[str]]:
    text = path.read_text(encoding="utf-8")
    return ast.parse(text, filename=str(path)), text.splitlines()


def _rel(path: Path) -> str:
    return path.relative_to(PKG).as_posix()


def _targets(module: str, path: Path, node: ast.Import | ast.ImportFrom) -> list[str]:
    """The modules of ours that ``node`` imports (``from pkg import sub`` → ``pkg.sub``)."""
    mods = _modules()
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name.split(".")[0] == "fishmocap"]
    if node.level:
        base = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
        base = base[: len(base) - (node.level - 1)]
        name = ".".join(base + ([node.module] if node.module else []))
    else:
        name = node.module or ""
    if name.split(".")[0] != "fishmocap":
        return []
    subs = [f"{name}.{a.name}" for a in node.names if f"{name}.{a.name}" in mods]
    rest = [a for a in node.names if f"{name}.{a.name}" not in mods]
    return subs + ([name] if rest or not subs else [])


_LATE = re.compile(r"#\s*late:\s*\S")
_IMPORT_LINE = re.compile(r"^\s*(from\s+\S+\s+import\b|import\s+\S)")


def _late_reason(lines: list[str], node: ast.stmt) -> str | None:
    """The ``# late:`` comment on the import's lines, or heading its block of imports."""
    end = node.end_lineno or node.lineno
    for text in lines[node.lineno - 1 : end]:
        if m := _LATE.search(text):
            return text[m.start():].strip()
    i = node.lineno - 2  # the line above, then up through the imports and comments above
    while i >= 0:
        text = lines[i].strip()
        if m := _LATE.search(text):
            return text[m.start():].strip()
        if not (text.startswith("#") or _IMPORT_LINE.match(lines[i]) or text.startswith(")")
                or (text.endswith(",") and not text.startswith("def "))):
            return None
        i -= 1
    return None


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


@functools.cache
def _imports() -> tuple[Import, ...]:
    out: list[Import] = []
    for module, path in _modules().items():
        tree, lines = _source(path)
        funcs = [n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)]
        inside = {id(n) for f in funcs for n in ast.walk(f) if n is not f}
        typing = {id(n) for b in ast.walk(tree) if isinstance(b, ast.If) and _is_type_checking(b.test)
                  for s in b.body for n in ast.walk(s)}
        for node in ast.walk(tree):
            if not isinstance(node, ast.Import | ast.ImportFrom):
                continue
            late = id(node) in inside
            reason = _late_reason(lines, node) if late else None
            for target in _targets(module, path, node):
                out.append(Import(module, target, _rel(path), node.lineno, late, reason, id(node) in typing))
    return tuple(out)


def _floor(module: str) -> int:
    parts = module.split(".")
    key = parts[1] if len(parts) > 1 else parts[0]
    for i, (_, names) in enumerate(LAYERS):
        if key in names:
            return i
    raise AssertionError(f"{module}: on no floor of LAYERS (add it, and to docs/ARCHITECTURE.md)")


# --- the checks: each yields every violation --------------------------------------------------


def check_module_length() -> Iterator[Violation]:
    for path in _modules().values():
        n = len(_source(path)[1])
        if n > MAX_LINES:
            yield Violation(_rel(path), n, f"{n} lines (at most {MAX_LINES})")


def check_positional_parameters() -> Iterator[Violation]:
    for path in _modules().values():
        tree, _ = _source(path)
        methods = {id(f) for c in ast.walk(tree) if isinstance(c, ast.ClassDef) for f in c.body}
        for node in ast.walk(tree):
            if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
                continue
            params = [a.arg for a in node.args.posonlyargs + node.args.args]
            if id(node) in methods and params and params[0] in ("self", "cls"):
                params = params[1:]
            if len(params) > MAX_POSITIONAL:
                name = getattr(node, "name", "<lambda>")
                yield Violation(_rel(path), node.lineno,
                                f"{name}() takes {len(params)} positional parameters "
                                f"(at most {MAX_POSITIONAL}; make the rest keyword-only or a dataclass)")


def check_late_imports() -> Iterator[Violation]:
    for imp in _imports():
        if imp.late and imp.reason is None:
            yield Violation(imp.path, imp.line,
                            f"import of {imp.target} inside a function without a '# late: <why>' comment")


def _graph() -> dict[str, dict[str, Import]]:
    """module → {imported module: the first import}: module-level imports that run and the
    late ones that give no reason."""
    graph: dict[str, dict[str, Import]] = {m: {} for m in _modules()}
    for imp in _imports():
        runs = not imp.typing_only and (not imp.late or imp.reason is None)
        if imp.target in graph and imp.target != imp.source and runs:
            graph[imp.source].setdefault(imp.target, imp)
    return graph


def check_import_circles() -> Iterator[Violation]:
    graph = _graph()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                components.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    for comp in components:
        members = set(comp)
        for v in comp:
            for w, imp in sorted(graph[v].items()):
                if w in members:
                    yield Violation(imp.path, imp.line,
                                    f"{v} imports {w}{' (late)' if imp.late else ''}, "
                                    f"in the circle {' ↔ '.join(comp)}")


def check_layering() -> Iterator[Violation]:
    for imp in _imports():
        a, b = _floor(imp.source), _floor(imp.target)
        if b > a and (imp.source, imp.target) not in UPWARD:
            yield Violation(imp.path, imp.line,
                            f"{imp.source} ({LAYERS[a][0]}) imports {imp.target} ({LAYERS[b][0]}), "
                            f"a floor up{' (late)' if imp.late else ''}")


CHECKS = {
    "module_length": check_module_length,
    "positional_parameters": check_positional_parameters,
    "late_imports": check_late_imports,
    "import_circles": check_import_circles,
    "layering": check_layering,
}


@pytest.mark.parametrize("check", list(CHECKS))
def test_structure(check: str) -> None:
    """No violation of the rule anywhere in the package."""
    found = list(CHECKS[check]())
    assert not found, f"{len(found)} violation(s) of {check}:\n" + "\n".join(map(str, found))


def test_checks_can_fail(tmp_path: Path) -> None:
    """The parsers see what they are meant to: a late import, its reason, a long signature."""
    lines = ["def f():", "    # late: a real cycle", "    from .a import b", "    from .c import d",
             "", "    x = 1", "    from .e import f"]
    tree = ast.parse("\n".join(lines))
    body = tree.body[0].body  # type: ignore[attr-defined]
    assert _late_reason(lines, body[0]) == "# late: a real cycle"
    assert _late_reason(lines, body[1]) == "# late: a real cycle"  # same block
    assert _late_reason(lines, body[3]) is None
    sig = ast.parse("def g(a, b, c, d, e, f, g, h, i, j, k, *, l): pass").body[0]
    assert len(sig.args.args) == 11  # type: ignore[attr-defined]
