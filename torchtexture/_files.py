"""Writing files so that a failure never leaves half a file (shared by every wing)."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path


def atomic_write(path: str | os.PathLike, write: Callable[[Path], None],
                 suffix: str = ".tmp") -> Path:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it to ``path``.

    A failure (an exception, a full disk) leaves any earlier file of that name as it was and
    no temporary file behind. The file gets the mode a plain ``open()`` would give it.
    ``suffix`` ends the temporary name, for writers that read the format from it (``.gif``).
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix, dir=target.parent)
    os.close(fd)
    tmp = Path(name)
    try:
        write(tmp)
        umask = os.umask(0)  # mkstemp makes the file private (0600)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()
    return target


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """``text`` (UTF-8, ``\\n`` line ends) written atomically to ``path``."""
    return atomic_write(path, lambda p: p.write_text(text, encoding="utf-8", newline="\n"))
