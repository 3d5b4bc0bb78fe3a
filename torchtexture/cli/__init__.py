"""Command line: ``torchtexture fit | sample | crowd | check | info``.

Each subcommand is one module of this package with ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int``, registered in :func:`build_parser`.
Errors of torchtexture's own (bad files, bad options) and file-system errors print one clear
line and exit with status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import sys

from ..errors import TorchTextureError
from . import check, crowd, fit, info, sample

COMMANDS = (fit, sample, crowd, check, info)


def build_parser() -> argparse.ArgumentParser:
    """The ``torchtexture`` parser with one subparser per module of :data:`COMMANDS`."""
    p = argparse.ArgumentParser(prog="torchtexture", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        sp = sub.add_parser(command.NAME, help=command.HELP, description=command.HELP)
        command.add_arguments(sp)
        sp.set_defaults(run=command.run)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except (TorchTextureError, OSError, KeyError, ValueError) as e:
        msg = e.args[0] if isinstance(e, KeyError) and e.args else e
        if isinstance(e, OSError) and e.filename:
            msg = f"{e.filename}: {e.strerror or e}"
        print(f"torchtexture {args.command}: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
