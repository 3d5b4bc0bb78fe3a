"""``torchtexture check`` (and ``eval/footskate.py``): the physical check of BVH takes and of
raw samples of a style model, as a table on stdout, a JSON file and plots.

The one place where style models are loaded and sampled for the check (``--model``): the
``physics`` wing knows nothing of ``style``.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

from .._files import atomic_write_text
from ..errors import PhysicsError
from ..motion.bvh import read_bvh
from ..motion.motion import Motion
from ..physics.checks import CheckParams, PhysicsReport, check_motions, parse_floor
from ..physics.dynamics import TrackingParams
from ..physics.report import dynamic_section, format_table, mean_row, plot_report
from ..style.model import StyleModel

NAME = "check"
HELP = "physical check in MuJoCo: foot skating, penetration, float"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``torchtexture check`` and ``eval/footskate.py``."""
    p.add_argument("files", nargs="*", help="BVH takes to check (one table row each)")
    p.add_argument("--model", help="a saved StyleModel (.pt): also check samples from it")
    p.add_argument("-n", "--samples", type=int, default=8,
                   help="samples to draw from --model (default 8)")
    p.add_argument("--seconds", type=float, default=10.0, help="length of each sample (s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the samples")
    p.add_argument("--refine", action="store_true",
                   help="check refined samples (feet pinned on their own timelines), not raw")
    p.add_argument("--floor", default="0",
                   help="floor height in metres (BVH y), or 'auto' to estimate it from the "
                        "planted feet (default 0: the file's y = 0)")
    p.add_argument("--fps", type=float, default=None,
                   help="resample every take to this frame rate first, so takes at different "
                        "rates (120 Hz mocap, 30 fps samples) are compared at one rate")
    p.add_argument("--keep-first-frame", action="store_true",
                   help="keep frame 0 even when it is a reference pose (CMU 35_*: a T-pose)")
    p.add_argument("--out", default="out/footskate",
                   help="folder for footskate.json and the plots (default out/footskate)")
    p.add_argument("--no-plots", action="store_true", help="write the JSON only")
    p.add_argument("--dynamic", action="store_true",
                   help="also PD-track each take in simulation and report how long the "
                        "humanoid stays up (a separate table and JSON key 'dynamic')")
    p.add_argument("--dynamic-helper", action="store_true",
                   help="--dynamic, with the root pushed towards the reference by a helper "
                        "force (reported in N)")


def load_takes(paths: Sequence[str | Path], keep_first_frame: bool = False,
               fps: float | None = None) -> tuple[list[Motion], list[str]]:
    """BVH takes (frame 0 left out where it is a reference pose; resampled to ``fps`` if
    given), and notes about that."""
    motions, notes = [], []
    for path in paths:
        motion = read_bvh(path)
        if not keep_first_frame:
            kept = motion.without_reference_frame()
            if kept.num_frames < motion.num_frames:
                notes.append(f"{motion.name}: frame 0 is a reference pose, left out")
            motion = kept
        if fps is not None and abs(motion.fps - fps) > 1e-3 * fps:
            notes.append(f"{motion.name}: resampled from {motion.fps:.4g} to {fps:g} fps")
            motion = motion.resample(fps)
        motions.append(motion)
    return motions, notes


def check_files(paths: Sequence[str | Path], floor: float | str = 0.0,
                keep_first_frame: bool = False) -> tuple[list[PhysicsReport], list[str]]:
    """Reports of BVH files (one humanoid per skeleton), and notes about what was done."""
    motions, notes = load_takes(paths, keep_first_frame)
    return check_motions(motions, floor), notes


def sample_motions(model_path: str | Path, n: int, seconds: float, seed: int,
                   refine: bool = False) -> list[Motion]:
    """``n`` samples of a saved StyleModel: raw, or refined on their own timelines."""
    if n < 1:
        raise PhysicsError(f"the number of samples must be at least 1, got {n}")
    return StyleModel.load(model_path).sample(n, seconds=seconds, seed=seed, refine=refine)


def check_samples(model_path: str | Path, n: int, seconds: float, seed: int,
                  floor: float | str = 0.0) -> list[PhysicsReport]:
    """Reports of ``n`` raw samples of a saved StyleModel."""
    return check_motions(sample_motions(model_path, n, seconds, seed), floor)


def run(args: argparse.Namespace) -> int:
    """``torchtexture check`` / ``eval/footskate.py``: table on stdout, JSON and plots.

    With ``--dynamic`` a second, separate table: PD tracking in simulation
    (:mod:`torchtexture.physics.dynamics`), under the JSON key ``dynamic``.
    """
    if not args.files and not args.model:
        raise PhysicsError("give BVH files to check, or --model style.pt to check samples")
    floor = parse_floor(args.floor)
    floor = "auto" if floor is None else floor
    motions, notes = load_takes(args.files, args.keep_first_frame, getattr(args, "fps", None))
    reports = check_motions(motions, floor)
    rows = [r.to_dict() for r in reports]
    samples: list = []
    sample_reports: list[PhysicsReport] = []
    if args.model:
        refine = getattr(args, "refine", False)
        samples = sample_motions(args.model, args.samples, args.seconds, args.seed, refine)
        fps = getattr(args, "fps", None)
        if fps is not None:
            samples = [m.resample(fps) if abs(m.fps - fps) > 1e-3 * fps else m for m in samples]
        sample_reports = check_motions(samples, floor)
        rows.append(mean_row([r.to_dict() for r in sample_reports],
                             f"samples ({'refined' if refine else 'raw'}, mean of "
                             f"{len(samples)})"))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    payload = {"floor": floor, "params": asdict(CheckParams()), "rows": rows,
               "samples": [r.to_dict() for r in sample_reports], "notes": notes}
    dynamic_text = ""
    if getattr(args, "dynamic", False) or getattr(args, "dynamic_helper", False):
        payload["dynamic"], dynamic_text = dynamic_section(
            motions, [r.floor_m for r in reports], samples,
            [r.floor_m for r in sample_reports],
            TrackingParams(helper=getattr(args, "dynamic_helper", False)))
    if not args.no_plots:
        for r in reports + sample_reports:
            plot_report(r, out / f"{r.name}_feet.png")
    # the JSON last: a run that fails on the way leaves the previous report as it was
    atomic_write_text(out / "footskate.json", json.dumps(payload, indent=2))
    print(format_table(rows))
    for note in notes:
        print(f"note: {note}")
    print(f"floor: {'estimated per take' if floor == 'auto' else f'y = {floor:g} m'}; "
          f"replay speed is MuJoCo kinematics + collision per frame; wrote {out}/")
    if dynamic_text:
        print()
        print(dynamic_text)
    return 0

