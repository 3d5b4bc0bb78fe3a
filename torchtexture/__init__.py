"""torchtexture: endless new takes with the texture of a few seconds of mocap.

Pullen & Bregler 2002, "Synthesis of Cyclic Motions with Texture", with batched kernel
densities in torch and a physical check in MuJoCo.
"""

from .errors import BVHError, ContactError, PhysicsError, StyleModelError, TorchTextureError
from .motion.bvh import read_bvh, write_bvh
from .motion.motion import Motion
from .motion.skeleton import Skeleton
from .style.model import StyleModel

__all__ = [
    "BVHError",
    "ContactError",
    "Motion",
    "PhysicsError",
    "Skeleton",
    "StyleModel",
    "StyleModelError",
    "TorchTextureError",
    "read_bvh",
    "write_bvh",
]
__version__ = "0.1.0"
