"""Command line: ``torchtexture fit | sample | check | info``.

Each subcommand is an entry of :data:`torchtexture.cli_commands.COMMANDS` (arguments and a
``run(args) -> int``), registered in :func:`build_parser`. Errors of torchtexture's own (bad
files, bad options) and file-system errors print one clear line and exit with status 2, never
a traceback.
"""

from __future__ import annotations

import argparse
import sys

from .errors import TorchTextureError


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="torchtexture", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    # Each module registers its own subcommand (name, help, add_arguments, run).
    from . import cli_commands

    for name, help_, add_args, run in cli_commands.COMMANDS:
        sp = sub.add_parser(name, help=help_, description=help_)
        add_args(sp)
        sp.set_defaults(run=run)
    return p


def main(argv: list[str] | None = None) -> int:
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
