"""The paper's Figures 2, 3 and 4 on real CMU takes.

    python eval/figures.py OUT_DIR [--normal 35_01] [--funky 131_01] [--bands K]

writes ``fig2_hip_phases.png`` (left hip angle with the phases marked), ``fig3_hip_bands.png``
(its frequency bands, highest at the top) and ``fig4_knee_vs_hip.png`` (knee vs hip angle of
the normal and the funky walk side by side). The hip and knee are found from the left foot by
topology (ankle -> parent knee -> parent hip); the flexion angle is the joint's rotation
channel with the largest variance. A reference first frame is left out when detected.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from torchtexture import Motion, read_bvh  # noqa: E402
from torchtexture.analysis.bands import decompose  # noqa: E402
from torchtexture.analysis.info import band_ranges, default_bands  # noqa: E402
from torchtexture.analysis.phases import (  # noqa: E402
    LEFT_FLAT,
    LEFT_TOE,
    RIGHT_FLAT,
    RIGHT_TOE,
    detect_contacts,
    find_feet,
)
from torchtexture.analysis.stats import leg_joints, main_rotation_column  # noqa: E402
from torchtexture.data import CMU_ACK, cmu_take  # noqa: E402
from torchtexture.motion.motion import unwrap_rotations  # noqa: E402

# Figure 2's markers: right flat green circle, right toe magenta triangle, left flat blue star,
# left toe red square.
PHASE_STYLE = {
    RIGHT_FLAT: ("right foot flat", "o", "tab:green"),
    RIGHT_TOE: ("right toe", "^", "m"),
    LEFT_FLAT: ("left foot flat", "*", "b"),
    LEFT_TOE: ("left toe", "s", "r"),
}


def load_take(name: str) -> Motion:
    """A CMU take by name, without its reference first frame when it has one."""
    return read_bvh(cmu_take(name)).without_reference_frame()


def left_leg(motion: Motion) -> tuple[int, int]:
    """Joint indices ``(hip, knee)`` of the left leg, found from the left foot."""
    return leg_joints(motion.skeleton, find_feet(motion.skeleton)["left"])


def flexion_angle(motion: Motion, joint: int) -> tuple[str, np.ndarray]:
    """Name and values ``(T,)`` (deg, unwrapped) of ``joint``'s rotation channel with the
    largest variance: the flexion axis of a hip or knee in a walk."""
    sk = motion.skeleton
    ch = unwrap_rotations(sk, motion.channels)
    best = main_rotation_column(ch, sk, joint)
    return f"{sk.names[joint]}.{sk.channels[best].bvh_name}", ch[:, best]


def figure2(motion: Motion, path: Path, every: int = 3) -> Path:
    """Left hip angle over time with each frame's phase marked (markers every ``every``)."""
    hip, _ = left_leg(motion)
    name, angle = flexion_angle(motion, hip)
    labels = detect_contacts(motion).labels
    t = np.arange(motion.num_frames) / motion.fps
    fig, ax = plt.subplots(figsize=(9, 4.4))
    ax.plot(t, angle, color="0.75", lw=1, zorder=1)
    shown = np.zeros(motion.num_frames, dtype=bool)
    shown[::every] = True
    for lab, (text, marker, colour) in PHASE_STYLE.items():
        k = shown & (labels == lab)
        ax.scatter(t[k], angle[k], marker=marker, s=22, color=colour, label=text, zorder=2)
    other = shown & ~np.isin(labels, list(PHASE_STYLE))
    if other.any():
        ax.scatter(t[other], angle[other], marker=".", s=12, color="k",
                   label="both flat / flight", zorder=2)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"{name} (deg)")
    ax.set_title(f"Fig. 2 — left hip angle with the phases marked ({motion.name})")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), fontsize=8, ncol=5,
              frameon=False)
    return _save(fig, path)


def figure3(motion: Motion, path: Path, bands: int | None = None) -> Path:
    """Frequency bands of the left hip angle, highest frequencies at the top."""
    hip, _ = left_leg(motion)
    name, angle = flexion_angle(motion, hip)
    K = bands or default_bands(motion.fps, motion.num_frames)
    b = decompose(angle, K)  # (K, T), lowest first
    ranges = band_ranges(K, motion.fps)
    t = np.arange(motion.num_frames) / motion.fps
    fig, axes = plt.subplots(K, 1, figsize=(9, 1.3 * K + 1), sharex=True)
    for row, k in enumerate(range(K - 1, -1, -1)):
        ax = axes[row]
        if k == 0:
            ax.plot(t, angle, color="0.7", lw=2, label="hip angle (sum of bands)")
            ax.legend(loc="upper right", fontsize=7)
        ax.plot(t, b[k], color="tab:blue", lw=1)
        lo, hi = ranges[k]
        ax.set_ylabel(f"band {k}\n{lo:.3g}–{hi:.3g} Hz", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(f"Fig. 3 — frequency bands of {name} ({motion.name}, degrees; "
                      "each band on its own scale)", fontsize=9)
    return _save(fig, path)


def figure4(normal: Motion, funky: Motion, path: Path) -> Path:
    """Knee vs hip angle at every frame, normal walk and funky walk side by side."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5))
    for ax, m, title in ((axes[0], normal, "(a) normal walk"), (axes[1], funky, "(b) funky walk")):
        hip, knee = left_leg(m)
        hname, h = flexion_angle(m, hip)
        kname, k = flexion_angle(m, knee)
        ax.plot(h, k, color="0.85", lw=0.6, zorder=1)
        ax.scatter(h, k, c=np.arange(len(h)) / m.fps, s=5, cmap="viridis", zorder=2)
        ax.set_xlabel(f"hip: {hname} (deg)")
        ax.set_ylabel(f"knee: {kname} (deg)")
        ax.set_title(f"{title} — {m.name}")
    sm = plt.cm.ScalarMappable(cmap="viridis")
    fig.colorbar(sm, ax=axes, label="time in take (start → end)", ticks=[])
    fig.suptitle("Fig. 4 — knee vs hip angle at each frame")
    return _save(fig, path, tight=False)


def _save(fig, path: Path, tight: bool = True) -> Path:
    if tight:
        fig.tight_layout()
    fig.text(0.005, 0.005, "Data: mocap.cs.cmu.edu", fontsize=6, color="0.5")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", type=Path, help="folder for the PNG files")
    p.add_argument("--normal", default="35_01", help="CMU take of the normal walk")
    p.add_argument("--funky", default="131_01", help="CMU take of the funky walk")
    p.add_argument("--bands", type=int, default=None, help="bands in Figure 3")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    normal, funky = load_take(args.normal), load_take(args.funky)
    written = [
        figure2(normal, args.out / "fig2_hip_phases.png"),
        figure3(normal, args.out / "fig3_hip_bands.png", args.bands),
        figure4(normal, funky, args.out / "fig4_knee_vs_hip.png"),
    ]
    for w in written:
        print(w)
    print(CMU_ACK)
    return 0


if __name__ == "__main__":
    sys.exit(main())
