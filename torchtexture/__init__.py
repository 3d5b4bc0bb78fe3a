"""torchtexture: endless new takes with the texture of a few seconds of mocap.

Pullen & Bregler 2002, "Synthesis of Cyclic Motions with Texture", with batched kernel
densities in torch and a physical check in MuJoCo.
"""

from .bvh import read_bvh, write_bvh
from .errors import BVHError, ContactError, StyleModelError, TorchTextureError
from .motion import Motion
from .skeleton import Skeleton
from .style import StyleModel

__all__ = [
    "BVHError",
    "ContactError",
    "Motion",
    "Skeleton",
    "StyleModel",
    "StyleModelError",
    "TorchTextureError",
    "read_bvh",
    "write_bvh",
]
__version__ = "0.1.0"

