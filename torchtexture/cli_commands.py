"""The subcommands of the ``torchtexture`` command, one entry each.

``COMMANDS`` holds ``(name, help, add_arguments(parser), run(args) -> int)``. Keep each
command's body in the module that owns its concern; this file only wires arguments to it.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

Command = tuple[str, str, Callable[[argparse.ArgumentParser], None],
                Callable[[argparse.Namespace], int]]

COMMANDS: list[Command] = []
