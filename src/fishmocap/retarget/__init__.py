"""Retargeting (paper §V): MLS deformation, the two-level scheme (Alg. 2–3), Eq. 11, smoothing.

The names below are loaded on first use (PEP 562), so that importing a light submodule
(``retarget.params``, which the CLI reads to build its options) does not compile-load the
numba kernels of the others.
"""

from importlib import import_module

_WHERE = {
    "MLSDeformer": "mls",
    "PoseEdit": "edits",
    "load_edits": "edits",
    "save_edits": "edits",
    "Retargeter": "twolevel",
    "retarget_motion": "twolevel",
    "RetargetParams": "params",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str) -> object:
    if name in _WHERE:
        return getattr(import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
