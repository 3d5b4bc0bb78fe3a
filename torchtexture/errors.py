"""Exceptions users see. Each message says what was wrong and what to change."""

from __future__ import annotations


class TorchTextureError(Exception):
    """Base class of torchtexture's own errors."""


class BVHError(TorchTextureError, ValueError):
    """A BVH file is malformed. ``path`` and ``line`` (1-based, 0 = whole file) say where."""

    def __init__(self, path: str, line: int, message: str) -> None:
        self.path, self.line, self.message = path, line, message
        where = f"{path}, line {line}" if line else path
        super().__init__(f"{where}: {message}")


class ContactError(TorchTextureError, ValueError):
    """No foot contact could be found, or the feet could not be identified."""


class StyleModelError(TorchTextureError, ValueError):
    """A StyleModel cannot be fitted, sampled or loaded as asked."""


class PhysicsError(TorchTextureError, ValueError):
    """A motion or skeleton cannot be replayed or checked as given."""
