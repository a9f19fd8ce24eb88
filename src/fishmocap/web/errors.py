"""The editor's errors (one-line messages; the server maps them to HTTP statuses)."""

from __future__ import annotations

from ..errors import FishmocapError

__all__ = ["PathRefused", "ProjectError"]


class ProjectError(FishmocapError):
    """A project folder is incomplete or a request names something it does not hold."""


class PathRefused(ProjectError, ValueError):
    """A name or path from a request or project.json would leave the project folder."""
