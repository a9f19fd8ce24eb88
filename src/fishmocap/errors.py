"""The project's exception types: user-facing, one-line messages."""

from __future__ import annotations


class FishmocapError(Exception):
    """Base class: the CLI prints ``error: <message>`` and exits non-zero."""


class SourceError(FishmocapError):
    """A video, image sequence or camera cannot be opened or read."""


class NoFishError(FishmocapError):
    """No fish (moving object / main object) was found where one was required."""


class FormatError(FishmocapError, ValueError):
    """A motion file, model file or points file is malformed."""


class MissingDependencyError(FishmocapError, ImportError):
    """An optional dependency needed by the requested feature is not installed."""


class FeatureError(FishmocapError):
    """A contour is unusable for feature extraction (too small, degenerate, no fins…).

    The capture pipeline turns it into an untracked frame; the model builder reports it.
    """


class RenderError(FishmocapError):
    """The renderer cannot be set up or was given unusable input."""


class DisplayError(FishmocapError):
    """No display for the live window (run with ``--headless``), or it cannot be opened."""
