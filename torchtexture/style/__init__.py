"""The paper's method: kernel densities, phase timing, the §3.2.1 sampler and the
:class:`StyleModel`. Imports :mod:`torchtexture.motion` and :mod:`torchtexture.analysis`."""

from .model import StyleModel

__all__ = ["StyleModel"]
