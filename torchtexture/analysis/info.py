"""What is in a take, in numbers (the summary behind ``torchtexture info``).

:func:`summarize` gathers a plain, JSON-ready ``dict`` (skeleton, frames, units, feet, steps,
phases, DOFs, frequency-band energies); :func:`format_summary` prints it for people.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping

import numpy as np

from ..errors import ContactError, TorchTextureError
from ..motion.bvh import KNOWN_SCALES
from ..motion.features import FeatureSpec
from ..motion.motion import Motion, has_reference_frame
from .bands import DEFAULT_WAVELET, band_energy, decompose, max_bands
from .floor import standing_floor
from .phases import PHASE_NAMES, ContactParams, detect_contacts, step_statistics


def default_bands(fps: float, num_frames: int, wavelet: str = DEFAULT_WAVELET) -> int:
    """Band count whose lowest band ends near 2 Hz (walk cycle and step rate below, texture
    above): 4 bands at 30 Hz, 6 at 120 Hz; never more than ``num_frames`` allows."""
    levels = max(1, round(math.log2(fps / 4.0)))
    return max(1, min(levels + 1, max_bands(num_frames, wavelet)))


def band_ranges(bands: int, fps: float) -> list[tuple[float, float]]:
    """Nominal frequency range (Hz) of each band, lowest first, ``(K,)`` of ``(lo, hi)``."""
    level = bands - 1
    out = [(0.0, fps / 2 ** (level + 1))]
    for k in range(1, bands):
        j = level - k + 1  # detail level of band k
        out.append((fps / 2 ** (j + 1), fps / 2**j))
    return out


def _unit_name(scale: float) -> str:
    for name, s in KNOWN_SCALES.items():
        if abs(scale - s) <= 1e-9 * s:
            return name
    return "custom"


def _channel_layout(motion: Motion) -> dict[str, int]:
    """Count of joints per channel layout, e.g. ``{"XYZ position + ZYX rotation": 1, ...}``."""
    sk = motion.skeleton
    layouts: Counter[str] = Counter()
    for j in range(sk.num_joints):
        if sk.is_end_site[j]:
            continue
        pos = "".join(c.bvh_name[0] for c in sk.channels if c.joint == j and c.kind == "position")
        rot = sk.rotation_order(j)
        parts = ([f"{pos} position"] if pos else []) + ([f"{rot} rotation"] if rot else [])
        layouts[" + ".join(parts) or "no channels"] += 1
    return dict(layouts)


def summarize(motion: Motion, *, bands: int | None = None, feet: Mapping | None = None,
              params: ContactParams | None = None, skip_reference: bool = True,
              scale_detected: bool | None = None) -> dict:
    """Figures of one take as a JSON-ready ``dict``.

    Args:
        motion: the take (as read, in metres).
        bands: number of frequency bands; ``None`` picks :func:`default_bands`.
        feet: foot override for :func:`~torchtexture.motion.feet.find_feet`.
        params: contact detector thresholds.
        skip_reference: analyse without frame 0 when it is a reference pose
            (:func:`~torchtexture.motion.has_reference_frame`).
        scale_detected: whether the unit was detected (``True``) or given (``False``).

    Units: metres, seconds, degrees. Band energy is the variance of a band (deg²) summed over
    the joint-angle DOFs (every modelled rotation channel, the root's with heading removed);
    ``share`` is each band's part of that sum, ``mean_share_per_dof`` the band's part of each
    angle's variance averaged over the angles (not dominated by one wild channel).
    """
    sk = motion.skeleton
    ref = has_reference_frame(motion)
    m = motion.drop_first_frame() if ref and skip_reference else motion
    out: dict = {
        "name": motion.name,
        "joints": sk.num_joints,
        "end_sites": int(sum(sk.is_end_site)),
        "channels": sk.num_channels,
        "channel_layouts": _channel_layout(motion),
        "frames": motion.num_frames,
        "fps": motion.fps,
        "duration_s": motion.duration,
        "scale_m_per_unit": motion.scale,
        "unit": _unit_name(motion.scale),
        "scale_detected": scale_detected,
        "reference_frame": ref,
        "analysed_frames": m.num_frames,
    }
    root = m.root_positions()
    path = np.linalg.norm(np.diff(root[:, [0, 2]], axis=0), axis=1).sum()
    out["root_path_m"] = float(path)
    out["root_speed_m_s"] = float(path / max(m.duration - 1.0 / m.fps, 1e-9))
    out.update(_contacts_summary(m, feet, params))
    out.update(_bands_summary(m, bands))
    return out


def _contacts_summary(m: Motion, feet: Mapping | None, params: ContactParams | None) -> dict:
    try:
        c = detect_contacts(m, feet=feet, params=params)
    except ContactError as e:
        return {"contacts_error": str(e)}
    names = m.skeleton.names
    st = step_statistics(c)
    durations = c.phase_durations()
    counts = np.bincount(c.labels, minlength=len(PHASE_NAMES))
    phases = {}
    for k, name in enumerate(PHASE_NAMES):
        d = durations[name]
        if counts[k] == 0:
            continue
        phases[name] = {
            "runs": len(d),
            "mean_s": float(np.mean(d)) if d else None,
            "std_s": float(np.std(d)) if d else None,
            "share": float(counts[k] / len(c.labels)),
        }
    nan_none = {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in st.items()}
    return {
        "feet": {s: {"ankle": names[f.ankle], "toe": names[f.toe], "tip": names[f.tip]}
                 for s, f in c.feet.items()},
        "floor_m": c.floor,
        "standing_floor_m": _standing_floor(m, feet),
        "steps": {s: sum(1 for x in c.steps if x.foot == s) for s in ("left", "right")},
        "step_length_m": nan_none["step_length_mean"],
        "step_length_std_m": nan_none["step_length_std"],
        "step_time_s": nan_none["step_time_mean"],
        "step_time_std_s": nan_none["step_time_std"],
        "cadence_steps_per_min": nan_none["cadence"],
        "phases": phases,
    }


def _standing_floor(m: Motion, feet: Mapping | None) -> float | None:
    """:func:`~torchtexture.analysis.floor.standing_floor` of the take at its own rate (what
    ``StyleModel(floor="auto")`` lowers it by, there measured at the model's rate), or
    ``None`` where it cannot be found (fewer than 2 frames)."""
    try:
        return float(standing_floor(m, feet))
    except (TorchTextureError, ValueError):
        return None


def _bands_summary(m: Motion, bands: int | None) -> dict:
    spec = FeatureSpec.from_motions([m])
    table, _ = spec.encode(m)
    angle_cols = [k for k, i in enumerate(spec.modelled) if spec.channels[i] >= 0
                  and spec.skeleton.channels[spec.channels[i]].kind == "rotation"]
    K = default_bands(m.fps, m.num_frames) if bands is None else int(bands)
    energy = band_energy(decompose(table[:, angle_cols], K))  # (K, D) deg^2
    total = energy.sum(axis=1)
    per_dof = energy / np.maximum(energy.sum(axis=0, keepdims=True), 1e-300)  # (K, D)
    return {
        "dofs": {"modelled": spec.num_dofs, "constant": len(spec.names) - spec.num_dofs,
                 "joint_angles": len(angle_cols)},
        "bands": {
            "count": K,
            "wavelet": DEFAULT_WAVELET,
            "hz": [list(r) for r in band_ranges(K, m.fps)],
            "energy_deg2": [float(e) for e in total],
            "share": [float(e / max(total.sum(), 1e-300)) for e in total],
            "mean_share_per_dof": [float(v) for v in (per_dof.mean(axis=1) if angle_cols
                                                       else np.zeros(K))],
        },
    }


# ------------------------------------------------------------------------ printing
def _fmt(x: float | None, spec: str = ".2f") -> str:
    return "n/a" if x is None else format(x, spec)


def format_summary(s: Mapping) -> str:
    """A few aligned lines for people from a :func:`summarize` dict."""
    lines = [f"{s['name']}"]

    def row(key: str, text: str) -> None:
        lines.append(f"  {key:<12} {text}")

    layouts = ", ".join(f"{n} × {k}" for k, n in s["channel_layouts"].items())
    row("skeleton", f"{s['joints']} joints ({s['end_sites']} End Sites), {s['channels']} "
                    f"channels: {layouts}")
    ref = "; frame 0 is a reference pose, left out below" if s["reference_frame"] else ""
    row("frames", f"{s['frames']} at {s['fps']:.6g} fps ({s['duration_s']:.2f} s){ref}")
    how = {True: "detected from leg length", False: "given", None: ""}[s.get("scale_detected")]
    row("units", f"{s['unit']} ({s['scale_m_per_unit']:.6g} m per unit)"
                 + (f", {how}" if how else ""))
    row("root", f"{s['root_path_m']:.2f} m travelled, {s['root_speed_m_s']:.2f} m/s on average")
    if "contacts_error" in s:
        row("contacts", f"none: {s['contacts_error']}")
    else:
        f = s["feet"]
        row("feet", "; ".join(f"{side} {f[side]['ankle']} (heel) / {f[side]['toe']} (toe)"
                              for side in ("left", "right")))
        row("steps", f"left {s['steps']['left']}, right {s['steps']['right']}; step length "
                     f"{_fmt(s['step_length_m'])} ± {_fmt(s['step_length_std_m'])} m; cadence "
                     f"{_fmt(s['cadence_steps_per_min'], '.0f')} steps/min "
                     f"({_fmt(s['step_time_s'])} ± {_fmt(s['step_time_std_s'])} s per step)")
        fl = s.get("standing_floor_m")
        if fl is not None:
            row("floor", f"still feet at y = {1e3 * fl:+.1f} mm (median lowest sole point, at "
                         "this rate; fit moves each take onto its floor, measured at the "
                         "model's rate)")
        first = True
        for name, p in s["phases"].items():
            mean = "cut by the take's ends" if p["mean_s"] is None else \
                f"{p['mean_s']:.3f} ± {p['std_s']:.3f} s × {p['runs']}"
            row("phases" if first else "", f"{name:<11} {mean:<24} {100 * p['share']:5.1f}% "
                                           "of frames")
            first = False
    d = s["dofs"]
    row("DOFs", f"{d['modelled']} modelled ({d['joint_angles']} joint angles), {d['constant']} "
                "constant")
    b = s["bands"]
    row("bands", f"{b['count']} ({b['wavelet']} stationary MRA): variance per band summed over "
                 f"the {d['joint_angles']} joint angles,")
    row("", "share of that sum, and mean share per angle")
    for k, ((lo, hi), e, sh, ms) in enumerate(zip(b["hz"], b["energy_deg2"], b["share"],
                                                  b["mean_share_per_dof"], strict=True)):
        row("", f"band {k}  {lo:5.2f}–{hi:5.2f} Hz  {e:10.1f} deg²  {100 * sh:5.1f}%  "
                f"{100 * ms:5.1f}%")
    return "\n".join(lines)
