"""The browser editor for captured and retargeted frames (see docs/editor.md).

:func:`~fishmocap.web.server.run_editor` serves a project folder until interrupted;
:func:`~fishmocap.web.server.make_server` returns a bound server (for tests and embedding).
"""

from .server import make_server, run_editor

__all__ = ["make_server", "run_editor"]
