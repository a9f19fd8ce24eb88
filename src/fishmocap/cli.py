"""Command-line interface (thin: parses arguments, calls the library, prints)."""

from __future__ import annotations

import argparse
import sys

from . import __version__
from .errors import FishmocapError


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fishmocap", description=__doc__)
    p.add_argument("--version", action="version", version=f"fishmocap {__version__}")
    p.add_subparsers(dest="command", metavar="COMMAND")
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except FishmocapError as exc:
        print(f"fishmocap: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("fishmocap: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
