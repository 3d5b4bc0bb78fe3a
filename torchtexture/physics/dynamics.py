"""Dynamic check: PD-track a motion in a MuJoCo simulation and time how long it stays up.

A separate figure from the kinematic check of :mod:`torchtexture.physics.checks` (not part
of Phys-Err): the humanoid of :func:`~torchtexture.physics.humanoid.build_humanoid` starts in the
reference pose and velocity of frame 0 and is simulated at the MuJoCo timestep (2 ms) while
every ball joint is driven towards the reference orientation, the reference being
interpolated between frames at constant velocity (slerp for rotations). The root is a free
joint and unactuated, so the figure says whether joint torques alone carry the motion —
open-loop tracking of mocap without a balance controller falls within a few steps of
walking; a standing pose stays up. ``helper=True`` adds a PD force and torque on the root
towards the reference root ("hand of God" residual force, off by default) and reports how
much of it was needed.

Control: stable PD in MuJoCo's implicit integrator. The torque on a joint is PD on the
*next* state, ``tau = kp (q_ref(t+dt) - q(t+dt)) + kd (v_ref - v(t+dt))`` with
``q(t+dt) = q(t) + dt v(t+dt)`` (Tan, Liu & Turk 2011). Its explicit part
``kp (q_ref(t+dt) - q(t)) + kd v_ref`` goes into ``qfrc_applied`` (quaternion differences
from ``mj_differentiatePos``, so ball joints get the rotation vector in the joint frame);
the velocity part ``-(kd + kp dt) v(t+dt)`` is joint damping, which the ``implicitfast``
integrator of ``models/scene.xml`` integrates implicitly (added to the 1 Nms/rad the
humanoid's ball joints already have). High gains therefore stay stable
at 2 ms without substeps, also on light joints (fingers).

Gains: a body standing on a joint buckles like an inverted pendulum unless the joint is
stiffer than ``m g h`` (body mass, gravity, height of the centre of mass at frame 0), so every
rotational degree of freedom gets ``kp = stiffness * m g h`` (default ``stiffness = 2``, about
1,300 Nm/rad for CMU's 70-kg humanoid; at 1 its rest pose already topples) and
``kd = 2 damping_ratio sqrt(kp I)``, ``I`` the diagonal of the mass matrix at frame 0 (the
inertia the joint moves with the joints below it held). Slide joints (non-root position
channels) get ``stiffness * m g / h`` N/m. The helper, when on, is the same PD on the six
root coordinates with ``kp = I (2 pi helper_frequency)^2``.

Fall: the humanoid is down at the first instant its root or its head (the highest joint of
the rest pose named "head", else the highest joint) is lower than ``fall_fraction`` (50 %)
of the reference height above the floor at that instant. ``upright_s`` is that time (the
simulated span when it never falls); errors are means over the upright part.

Deterministic: no randomness; MuJoCo's stepping is deterministic on one machine.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from ..errors import PhysicsError
from ..motion.skeleton import Skeleton
from .humanoid import Humanoid, build_humanoid, humanoid_for
from .replay import motion_qpos, validate_channels

GRAVITY = 9.81


@dataclass(frozen=True)
class TrackingParams:
    """Gains, fall rule and span of :func:`track` (SI units)."""

    stiffness: float = 2.0  # kp of rotational dofs in units of m g h (0: no control)
    damping_ratio: float = 1.0  # kd = 2 damping_ratio sqrt(kp I)
    fall_fraction: float = 0.5  # down when root or head is below this share of the reference
    seconds: float | None = None  # simulate at most this long (default: the whole take)
    timestep: float | None = None  # default: the model's (models/scene.xml: 2 ms)
    helper: bool = False  # PD force and torque on the root towards the reference root
    helper_frequency: float = 2.0  # Hz; helper kp = I (2 pi f)^2, critically damped
    stop_at_fall: bool = True  # stop simulating once down (the figures end there anyway)


@dataclass(frozen=True)
class TrackingResult:
    """The dynamic check of one motion; :meth:`to_dict` is JSON-ready.

    Attributes:
        name: the motion's name.
        seconds: span of the reference that was simulated (s).
        upright_s: time until the fall, or ``seconds`` when it stays up (s).
        upright_fraction: ``upright_s / seconds``.
        fell: whether it fell within ``seconds``.
        fall_reason: ``"root"``, ``"head"`` or ``""``.
        joint_error_deg: mean angle between simulated and reference joint orientations
            over the ball joints and the upright part (degrees).
        root_error_m: mean distance of the simulated root from the reference root (m).
        root_tilt_deg: mean angle between simulated and reference root orientations.
        helper_force_n: mean magnitude of the helper force on the root (N; 0 without).
        timestep: simulation step (s); steps: steps simulated.
        realtime: simulated seconds per wall-clock second.
    """

    name: str
    seconds: float
    upright_s: float
    upright_fraction: float
    fell: bool
    fall_reason: str
    joint_error_deg: float
    root_error_m: float
    root_tilt_deg: float
    helper_force_n: float
    helper: bool
    timestep: float
    steps: int
    realtime: float

    def to_dict(self) -> dict:
        return asdict(self)


# ------------------------------------------------------------------------ reference
@dataclass(frozen=True)
class Reference:
    """Reference trajectory in MuJoCo coordinates, floor at ``z = 0``.

    Attributes:
        qpos: ``(T, nq)`` per frame; qvel: ``(T, nv)`` constant velocity from frame ``k`` to
            ``k + 1`` (the last frame repeats the one before).
        root_height, head_height: ``(T,)`` above the floor (m).
        fps: frames per second.
    """

    qpos: np.ndarray
    qvel: np.ndarray
    root_height: np.ndarray
    head_height: np.ndarray
    fps: float

    @property
    def seconds(self) -> float:
        return (self.qpos.shape[0] - 1) / self.fps

    def at(self, model: mujoco.MjModel, t: float, out: np.ndarray) -> np.ndarray:
        """Reference ``qpos`` at time ``t`` into ``out`` ``(nq,)``; returns its velocity."""
        k = min(int(t * self.fps + 1e-9), self.qpos.shape[0] - 2)
        out[:] = self.qpos[k]
        mujoco.mj_integratePos(model, out, self.qvel[k], t - k / self.fps)
        return self.qvel[k]

    def heights(self, t: float) -> tuple[float, float]:
        """Reference root and head heights at time ``t`` (linear between frames)."""
        x = t * self.fps
        k = min(int(x + 1e-9), self.qpos.shape[0] - 2)
        a = x - k
        return ((1 - a) * self.root_height[k] + a * self.root_height[k + 1],
                (1 - a) * self.head_height[k] + a * self.head_height[k + 1])


def head_joint(skeleton: Skeleton) -> int:
    """The joint taken as the head: the highest rest-pose joint whose name has "head" in
    it, else the highest joint (End Sites included)."""
    rest = skeleton.rest_positions()
    named = [j for j, n in enumerate(skeleton.names) if "head" in n.lower()]
    pool = named or list(range(skeleton.num_joints))
    return max(pool, key=lambda j: rest[j, 1])


def reference(humanoid: Humanoid, motion, floor: float = 0.0) -> Reference:
    """The motion as a MuJoCo reference trajectory with the floor at ``z = 0``.

    Raises:
        PhysicsError: bad channels (shape, NaN) for the humanoid's skeleton.
    """
    ch = validate_channels(motion, humanoid.skeleton)
    m = humanoid.model
    qpos = motion_qpos(humanoid, ch)
    qpos[:, humanoid._qpos_map["free"] + 2] -= floor
    fps = float(motion.fps)
    T = qpos.shape[0]
    qvel = np.zeros((T, m.nv))
    for k in range(T - 1):
        mujoco.mj_differentiatePos(m, qvel[k], 1.0 / fps, qpos[k], qpos[k + 1])
    qvel[-1] = qvel[-2]
    head = head_joint(humanoid.skeleton)
    head_h = motion.positions()[:, head, 1] - floor
    return Reference(qpos, qvel, qpos[:, humanoid._qpos_map["free"] + 2].copy(), head_h, fps)


# ----------------------------------------------------------------------------- gains
def _dof_kinds(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Masks ``(nv,)``: rotational joint dofs, slide dofs, root (free joint) dofs."""
    jt = model.jnt_type[model.dof_jntid]
    free = jt == mujoco.mjtJoint.mjJNT_FREE
    slide = jt == mujoco.mjtJoint.mjJNT_SLIDE
    return ~(free | slide), slide, free


def joint_inertia(model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """Diagonal of the mass matrix ``(nv,)`` at ``qpos`` ``(nq,)``: the inertia each degree
    of freedom moves when the joints below it are rigid (armature included)."""
    d = mujoco.MjData(model)
    d.qpos[:] = qpos
    mujoco.mj_forward(model, d)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, d, full)
    return np.diag(full).copy()


def tracking_gains(model: mujoco.MjModel, qpos: np.ndarray, com_height: float,
                   params: TrackingParams) -> tuple[np.ndarray, np.ndarray]:
    """PD gains ``kp``, ``kd`` ``(nv,)`` per degree of freedom (see the module docstring).

    ``qpos`` ``(nq,)`` is the pose the inertias are taken at (frame 0); ``com_height`` the
    height of the centre of mass above the floor there (m).
    """
    inertia = joint_inertia(model, qpos)
    rot, slide, free = _dof_kinds(model)
    weight = float(model.body_mass.sum()) * GRAVITY
    h = max(com_height, 0.1)
    kp = np.zeros(model.nv)
    kp[rot] = params.stiffness * weight * h  # Nm/rad
    kp[slide] = params.stiffness * weight / h  # N/m
    if params.helper:
        kp[free] = inertia[free] * (2 * math.pi * params.helper_frequency) ** 2
    kd = 2.0 * params.damping_ratio * np.sqrt(kp * inertia)
    return kp, kd


def _check_params(p: TrackingParams) -> None:
    for name in ("stiffness", "damping_ratio", "helper_frequency"):
        if not (math.isfinite(getattr(p, name)) and getattr(p, name) >= 0):
            raise PhysicsError(f"TrackingParams.{name} must be a finite number >= 0, got "
                               f"{getattr(p, name)}")
    if not 0 < p.fall_fraction < 1:
        raise PhysicsError(f"TrackingParams.fall_fraction must be in (0, 1), got "
                           f"{p.fall_fraction}")
    for name in ("seconds", "timestep"):
        v = getattr(p, name)
        if v is not None and not (math.isfinite(v) and v > 0):
            raise PhysicsError(f"TrackingParams.{name} must be a positive number of seconds or "
                               f"None, got {v}")


def _tracking_model(humanoid: Humanoid, ref: Reference, params: TrackingParams
                    ) -> tuple[mujoco.MjModel, np.ndarray, np.ndarray]:
    """A copy of the humanoid's model with the PD damping added; ``kp``, ``kd`` ``(nv,)``."""
    model = copy.deepcopy(humanoid.model)
    if model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
        raise PhysicsError("the dynamic check needs an integrator that treats joint damping "
                           "implicitly (implicitfast, implicit or Euler); the scene uses RK4")
    if params.timestep is not None:
        model.opt.timestep = params.timestep
    dt = float(model.opt.timestep)
    d = mujoco.MjData(model)
    d.qpos[:] = ref.qpos[0]
    mujoco.mj_kinematics(model, d)
    mujoco.mj_comPos(model, d)
    com_height = float(d.subtree_com[0, 2])
    kp, kd = tracking_gains(model, ref.qpos[0], com_height, params)
    model.dof_damping[:] += kd + kp * dt  # the implicit velocity part of stable PD
    return model, kp, kd


# ---------------------------------------------------------------------------- track
def track(motion, humanoid: Humanoid | None = None, floor: float = 0.0,
          params: TrackingParams | None = None) -> TrackingResult:
    """PD-track ``motion`` in MuJoCo from its frame-0 pose and velocity; time the fall.

    Args:
        motion: a :class:`~torchtexture.Motion` (BVH axes, metres), at least 2 frames.
        humanoid: a humanoid built for this skeleton (built when ``None``); its model is
            copied, not changed.
        floor: floor height in metres (BVH ``y``), e.g. ``floor_m`` of a physics report.
        params: gains, fall rule, span, helper force.

    Raises:
        PhysicsError: bad channels, skeleton, floor or params, or the simulation diverged.
        ContactError: the skeleton has no detectable feet (when building).
    """
    prm = params or TrackingParams()
    _check_params(prm)
    if isinstance(floor, str) or not math.isfinite(float(floor)):
        raise PhysicsError(f"floor must be a finite height in metres, got {floor!r} (for "
                           "'auto', pass the floor_m of physics.check_report)")
    hum = humanoid or build_humanoid(motion.skeleton)
    if not hum.skeleton.same_layout(motion.skeleton):
        raise PhysicsError("the humanoid was built for a different skeleton than this motion's")
    ref = reference(hum, motion, float(floor))
    model, kp, kd = _tracking_model(hum, ref, prm)
    return _simulate(model, hum, ref, kp, kd, prm, getattr(motion, "name", "") or "motion")


def _dofadr(model: mujoco.MjModel, qposadr: int) -> int:
    """First degree of freedom of the joint whose ``qpos`` starts at ``qposadr``."""
    return int(model.jnt_dofadr[np.flatnonzero(model.jnt_qposadr == qposadr)[0]])


def _simulate(model: mujoco.MjModel, hum: Humanoid, ref: Reference, kp: np.ndarray,
              kd: np.ndarray, prm: TrackingParams, name: str) -> TrackingResult:
    """Step the tracking model; per step record the error ``q - q_ref`` ``(nv,)`` at ``t``."""
    dt = float(model.opt.timestep)
    span = ref.seconds if prm.seconds is None else min(prm.seconds, ref.seconds)
    n_steps = max(1, int(span / dt + 1e-9))
    d = mujoco.MjData(model)
    d.qpos[:] = ref.qpos[0]
    d.qvel[:] = ref.qvel[0]
    head_site = int(hum.site_ids[head_joint(hum.skeleton)])
    root_z = hum._qpos_map["free"] + 2
    root = _dofadr(model, hum._qpos_map["free"])
    q_ref, q_next = ref.qpos[0].copy(), np.empty(model.nq)
    dq = np.zeros(model.nv)
    err = np.zeros((n_steps, model.nv))
    helper_f = np.zeros(n_steps)
    diff, step = mujoco.mj_differentiatePos, mujoco.mj_step
    fall_n, reason, n = n_steps, "", 0
    t0 = time.perf_counter()
    for n in range(n_steps):
        t = n * dt
        diff(model, err[n], 1.0, q_ref, d.qpos)
        root_ref, head_ref = ref.heights(t)
        root_low = d.qpos[root_z] < prm.fall_fraction * root_ref
        v_ref = ref.at(model, t + dt, q_next)
        diff(model, dq, 1.0, d.qpos, q_next)
        d.qfrc_applied[:] = kp * dq + kd * v_ref
        step(model, d)  # computes the poses at t (site_xpos) before integrating to t + dt
        if prm.helper:  # explicit part plus the implicit damping MuJoCo applied
            helper_f[n] = np.linalg.norm(d.qfrc_applied[root:root + 3]
                                         + d.qfrc_damper[root:root + 3])
        if not np.isfinite(d.qpos).all():
            raise PhysicsError(f"{name}: the simulation diverged at t = {t:.3f} s; lower "
                               "TrackingParams.stiffness or the timestep")
        head_low = d.site_xpos[head_site, 2] < prm.fall_fraction * head_ref
        if (root_low or head_low) and not reason:
            fall_n, reason = n, "root" if root_low else "head"
            if prm.stop_at_fall:
                break
        q_ref, q_next = q_next, q_ref
    wall = time.perf_counter() - t0
    up = max(fall_n, 1)
    return _result(name, hum, model, err[:up], helper_f[:up], span,
                   fall_n * dt if reason else span, reason, prm, n + 1, wall)


def _result(name: str, hum: Humanoid, model: mujoco.MjModel, err: np.ndarray,
            helper_f: np.ndarray, span: float, upright: float, reason: str,
            prm: TrackingParams, steps: int, wall: float) -> TrackingResult:
    """Figures from the per-step errors ``(N, nv)`` and helper forces ``(N,)`` of the
    upright part."""
    balls = np.array([_dofadr(model, adr) for adr, _ in hum._qpos_map["ball"]], dtype=int)
    angles = np.linalg.norm(err[:, balls[:, None] + np.arange(3)], axis=-1)  # (N, B) rad
    root = _dofadr(model, hum._qpos_map["free"])
    dt = float(model.opt.timestep)
    return TrackingResult(
        name=name, seconds=span, upright_s=upright,
        upright_fraction=upright / span if span > 0 else 1.0, fell=bool(reason),
        fall_reason=reason,
        joint_error_deg=float(np.degrees(angles.mean())) if len(balls) else 0.0,
        root_error_m=float(np.linalg.norm(err[:, root:root + 3], axis=1).mean()),
        root_tilt_deg=float(np.degrees(np.linalg.norm(err[:, root + 3:root + 6], axis=1)
                                       .mean())),
        helper_force_n=float(helper_f.mean()), helper=prm.helper, timestep=dt, steps=steps,
        realtime=steps * dt / max(wall, 1e-12))


def track_motions(motions: Sequence, floors: Sequence[float],
                  params: TrackingParams | None = None) -> list[TrackingResult]:
    """:func:`track` of each motion on its floor (metres), one humanoid per skeleton."""
    if len(floors) != len(motions):
        raise PhysicsError(f"{len(motions)} motions but {len(floors)} floors")
    humanoids: list[Humanoid] = []
    return [track(m, humanoid_for(m.skeleton, humanoids), floor, params)
            for m, floor in zip(motions, floors, strict=True)]
