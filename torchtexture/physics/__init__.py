"""The physical sanity check in MuJoCo, knowing nothing of :mod:`torchtexture.style`.

``humanoid`` (the MjSpec builder), ``replay`` (qpos and kinematic replay), ``metrics`` (pure
metric functions), ``checks`` (:func:`check`, :func:`check_report`), ``dynamics`` (the
PD-tracking check) and ``report`` (tables and plots). Imports :mod:`torchtexture.motion` and
:mod:`torchtexture.analysis`.
"""

from ..errors import PhysicsError
from .checks import CheckParams, FootReport, PhysicsReport, check, check_report
from .humanoid import (
    Humanoid,
    HumanoidParams,
    build_humanoid,
    bvh_rotations_to_mujoco,
    bvh_to_mujoco,
    mujoco_to_bvh,
)
from .replay import Replay, box_corners, geom_lowest, motion_qpos, replay

__all__ = [
    "CheckParams",
    "FootReport",
    "Humanoid",
    "HumanoidParams",
    "PhysicsError",
    "PhysicsReport",
    "Replay",
    "box_corners",
    "build_humanoid",
    "bvh_rotations_to_mujoco",
    "bvh_to_mujoco",
    "check",
    "check_report",
    "geom_lowest",
    "motion_qpos",
    "mujoco_to_bvh",
    "replay",
]
