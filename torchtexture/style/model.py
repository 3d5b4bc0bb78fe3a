"""``StyleModel``: the public entry point (``from torchtexture import StyleModel``).

``fit`` analyses one or more takes of one skeleton — phases, frequency bands, the DOF table —
and keeps them as kernel-density tables; there is no training. ``sample`` draws new takes
with the paper's sequential conditional sampling. Parameters live in ``__init__`` as in
scikit-learn; fitted state ends in ``_``.
"""

from __future__ import annotations

import hashlib
import io
import math
import numbers
import os
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from .._files import atomic_write
from ..analysis.bands import DEFAULT_WAVELET, decompose, max_bands
from ..analysis.floor import FloorError, on_floor, standing_floor
from ..analysis.gait import GaitStats
from ..analysis.phases import PHASE_NAMES, ContactParams, detect_contacts, label_segments
from ..errors import ContactError, StyleModelError, TorchTextureError
from ..motion.features import ROOT_DERIVED, FeatureSpec
from ..motion.motion import Motion
from .phase_model import PhaseModel
from .plan import FootPlan
from .refine import RefineParams, RefineProblem
from .sampler import SamplerTables, build_tables, conditioning_levels
from .synthesis import (
    Synthesis,
    build_plan,
    check_band_reach,
    model_gait,
    refine_problem,
    synthesize,
)

FORMAT = "torchtexture.StyleModel"
FORMAT_VERSION = 4  # 4: band-limited draws (the `band_reach` parameter); 3: takes on their
#                    floor (`floor`); 2: the state is a checksummed payload; 1 (no checksum).
#                    1 and 2 load with floor=0.0, 1 to 3 with band_reach=None (as they drew)


class StyleModel:
    """Kernel-density model of a walk's texture (Pullen & Bregler 2002).

    Args:
        bands: number of additive frequency bands ``K``.
        order: ``N``, past values each DOF is conditioned on (paper: 4).
        sigma_scale: kernel width as a fraction of each feature's std (paper: 1/10).
        fps: frame rate the takes are resampled to and samples come out at.
        max_dims: at most this many dimensions per density (paper: 8); the parents a DOF is
            conditioned on fill what ``1 + order`` leaves.
        bandwidth: optional ``{dof name: σ}`` overriding the automatic kernel width of a DOF
            (in its own units, all bands).
        wavelet: PyWavelets wavelet of the band split.
        feet: optional foot joint override, e.g. ``{'left': 'LeftFoot', 'right': 'RightFoot'}``.
        drop_reference_frame: drop frame 0 of a take when it is a reference pose.
        progress_bandwidth: every density also conditions on how far the frame is through its
            phase (0..1) with this kernel σ, which keeps all DOFs in step with the phase
            timeline; ``None`` conditions on the phase label only, as the paper does.
        kernel: ``"diagonal"``, the paper's axis-aligned Gaussian kernels, or ``"full"``,
            kernels whose correlations follow the data's (shrunk towards the identity by
            ``shrinkage``); see the README for how they compare.
        shrinkage: weight of the identity in the full kernel's correlation.
        floor: where each take's floor is before it is analysed. ``"auto"``: where its feet
            stand (:func:`~torchtexture.analysis.floor.standing_floor`, what ``check --floor
            auto`` finds; CMU normal walks 6–8 mm above their ``y = 0``, funky walks 2–3 cm),
            so the walks sampled stand on ``y = 0`` as the actor stood on the floor, and
            refinement pins the feet to it without stretching the legs; a number: that height
            (metres, BVH ``y``) for every take; ``0.0`` takes them as recorded.
        band_reach: each sampled band keeps the frequencies of at most this many bands above
            its own (:func:`~torchtexture.analysis.bands.band_limited`): a real take's band
            has nothing higher, while the draws put a white jitter there — most of the funky
            walk's top band and its pelvis jumps. ``None`` keeps the draws as drawn (the
            paper).
    """

    def __init__(self, bands: int = 4, order: int = 4, sigma_scale: float = 0.1,
                 fps: float = 30.0, max_dims: int = 8, bandwidth: dict[str, float] | None = None,
                 wavelet: str = DEFAULT_WAVELET, feet: dict | None = None,
                 drop_reference_frame: bool = True,
                 progress_bandwidth: float | None = 0.05, kernel: str = "diagonal",
                 shrinkage: float = 1e-3, floor: float | str = "auto",
                 band_reach: int | None = 1) -> None:
        self.bands = bands
        self.order = order
        self.sigma_scale = sigma_scale
        self.fps = fps
        self.max_dims = max_dims
        self.bandwidth = dict(bandwidth or {})
        self.wavelet = wavelet
        self.feet = feet
        self.drop_reference_frame = drop_reference_frame
        self.progress_bandwidth = progress_bandwidth
        self.kernel = kernel
        self.shrinkage = shrinkage
        self.floor = floor
        self.band_reach = band_reach

    # ------------------------------------------------------------------ params
    def get_params(self) -> dict:
        return {"bands": self.bands, "order": self.order, "sigma_scale": self.sigma_scale,
                "fps": self.fps, "max_dims": self.max_dims, "bandwidth": dict(self.bandwidth),
                "wavelet": self.wavelet, "feet": self.feet,
                "drop_reference_frame": self.drop_reference_frame,
                "progress_bandwidth": self.progress_bandwidth, "kernel": self.kernel,
                "shrinkage": self.shrinkage, "floor": self.floor, "band_reach": self.band_reach}

    def _check_params(self) -> None:
        if not isinstance(self.bands, int) or self.bands < 1:
            raise StyleModelError(f"bands must be a whole number ≥ 1, got {self.bands!r}")
        if not isinstance(self.order, int) or self.order < 1:
            raise StyleModelError(f"order must be a whole number ≥ 1, got {self.order!r}")
        need = self.order + 1 + (self.progress_bandwidth is not None)
        if need > self.max_dims:
            raise StyleModelError(
                f"order {self.order} needs {need} dimensions per density (the value, {self.order}"
                f" past values{', the phase progress' if need > self.order + 1 else ''}) but "
                f"max_dims is {self.max_dims}: lower order or raise max_dims")
        if not self.sigma_scale > 0:
            raise StyleModelError(f"sigma_scale must be positive, got {self.sigma_scale}")
        if not self.fps > 0:
            raise StyleModelError(f"fps must be positive, got {self.fps}")
        if self.progress_bandwidth is not None and not self.progress_bandwidth > 0:
            raise StyleModelError("progress_bandwidth must be positive or None, got "
                                  f"{self.progress_bandwidth}")
        if self.kernel not in ("full", "diagonal"):
            raise StyleModelError(f"kernel must be 'full' or 'diagonal', got {self.kernel!r}")
        if not 0 < self.shrinkage <= 1:
            raise StyleModelError(f"shrinkage must be in (0, 1], got {self.shrinkage}")
        _check_floor(self.floor)
        check_band_reach(self.band_reach)

    @property
    def is_fitted(self) -> bool:
        return hasattr(self, "spec_")

    def _require_fitted(self) -> None:
        if not self.is_fitted:
            raise StyleModelError("this StyleModel is not fitted: call fit(takes) or "
                                  "StyleModel.load(path) first")

    # --------------------------------------------------------------------- fit
    def fit(self, takes: Motion | Sequence[Motion]) -> StyleModel:
        """Analyse ``takes`` (one Motion or several of one skeleton). Returns ``self``."""
        self._check_params()
        takes = [takes] if isinstance(takes, Motion) else list(takes)
        if not takes:
            raise StyleModelError("fit needs at least one take")
        first = takes[0]
        for m in takes[1:]:
            if not first.skeleton.same_layout(m.skeleton):
                raise StyleModelError(
                    f"take {m.name!r} has a different skeleton from {first.name!r} (joints, "
                    "channels or offsets differ): fit one style per skeleton")
        resampled = [self._resampled(m) for m in takes]
        min_frames = self.order + 2
        for m in resampled:
            if m.num_frames < min_frames:
                raise StyleModelError(
                    f"take {m.name!r} is {m.duration:.2f} s long, {m.num_frames} frames at the "
                    f"model's {self.fps:g} fps; order {self.order} needs at least {min_frames} "
                    "frames: use a longer take or a lower order")
            if self.bands > max_bands(m.num_frames, self.wavelet):
                raise StyleModelError(
                    f"take {m.name!r} has {m.num_frames} frames at {self.fps:g} fps, enough for "
                    f"at most {max_bands(m.num_frames, self.wavelet)} bands; bands={self.bands} "
                    "asks for more: lower bands")
        prepared, floors = zip(*(self._on_floor(m) for m in resampled), strict=True)
        labels = []
        for m in prepared:
            try:
                labels.append(detect_contacts(m, feet=self.feet, params=ContactParams()).labels)
            except ContactError as e:
                raise StyleModelError(f"cannot fit take {m.name!r}: {e}") from None
        labels = merge_rare_phases(labels, self.order + 1)
        spec = FeatureSpec.from_motions(prepared)
        if spec.num_dofs == 0:
            raise StyleModelError(
                f"take(s) {', '.join(repr(m.name) for m in prepared)} do not move: every "
                "channel is constant over the take, so there is no style to model; fit takes "
                "of a walk")
        unknown = set(self.bandwidth) - set(spec.dof_names)
        if unknown:
            raise StyleModelError(f"bandwidth names unknown DOFs {sorted(unknown)}; modelled "
                                  f"DOFs: {', '.join(spec.dof_names)}")
        tables = [spec.encode(m)[0] for m in prepared]
        bands = [torch.as_tensor(decompose(t, self.bands, self.wavelet)) for t in tables]
        self.spec_ = spec
        self.take_names_ = [m.name for m in prepared]
        self.floors_ = [float(f) for f in floors]
        self.scale_ = float(first.scale)
        self.band_takes_ = bands
        self.labels_ = [np.asarray(lab, dtype=np.int64) for lab in labels]
        self._build()
        return self

    def prepare(self, m: Motion) -> Motion:
        """The take as the model sees it: reference frame dropped, resampled to ``fps``, put
        on its floor (``floor``: its root lowered by the floor's height).

        Raises:
            StyleModelError: ``floor="auto"`` and the take's feet cannot be found.
        """
        return self._on_floor(self._resampled(m))[0]

    def _resampled(self, m: Motion) -> Motion:
        if self.drop_reference_frame:
            m = m.without_reference_frame()
        return m.resample(self.fps) if abs(m.fps - self.fps) > 1e-9 else m

    def _on_floor(self, m: Motion) -> tuple[Motion, float]:
        """``m`` put on its floor, and the floor's height (m, BVH ``y``) before."""
        _check_floor(self.floor)
        try:
            floor = standing_floor(m, self.feet) if self.floor == "auto" else float(self.floor)
            return on_floor(m, floor), floor
        except FloorError as e:
            raise StyleModelError(str(e)) from None
        except TorchTextureError as e:  # the feet: not found, or no length
            raise StyleModelError(f"cannot fit take {m.name!r} (finding its floor): {e}") \
                from None

    def _build(self) -> None:
        """Derived state (phase model, conditioning, kernel tables) from the analysis."""
        N = self.order
        self.phase_model_ = PhaseModel.fit(self.labels_)
        all_x = torch.cat([b[:, N:] for b in self.band_takes_], dim=1)  # (K, M, D)
        sigma = (self.sigma_scale * all_x.std(dim=1)).clamp(min=1e-8)
        for name, s in self.bandwidth.items():
            sigma[:, self.spec_.column(name)] = float(s)
        self.sigma_ = sigma
        skel = self.spec_.skeleton
        names = self.spec_.dof_names
        root_rot = np.asarray([j == 0 and n not in ROOT_DERIVED
                               for j, n in zip(self.spec_.dof_joints, names, strict=True)])
        extra = 0 if self.progress_bandwidth is None else 1
        self.levels_ = conditioning_levels(self.spec_.dof_joints, root_rot, skel.parents,
                                           all_x.sum(0).numpy(), self.max_dims - 1 - N - extra)
        self.__dict__.pop("_derived", None)
        self.tables_: SamplerTables = build_tables(
            self.band_takes_, self.labels_, self.levels_, N, sigma,
            self.phase_model_.labels, self.progress_bandwidth, self.kernel, self.shrinkage,
            self.phase_model_.typical_durations, dtype=torch.float64)
        # float64 draws: a character's kernel weights come out the same to the last bit
        # whatever the batch around it, so its walk depends only on (seed, index)

    # ------------------------------------------------------------------ sample
    def sample_tables(self, n: int = 1, seconds: float | None = None, frames: int | None = None,
                      seed: int | torch.Generator = 0, progress: bool = False
                      ) -> tuple[torch.Tensor, torch.Tensor]:
        """Sampled DOF tables and the phase timeline they were drawn in (raw, no plan).

        Returns:
            bands ``(n, K, T, D)`` (sum over ``K`` = DOF table) and phases ``(n, T)``.
        """
        syn = self.synthesize(n, seconds, frames, seed, progress=progress)
        return syn.raw_bands, syn.phases

    def sample(self, n: int = 1, seconds: float | None = None, frames: int | None = None,
               seed: int | torch.Generator = 0, progress: bool = False,
               plan: FootPlan | Sequence[FootPlan] | None = None, refine: bool = False,
               refine_params: RefineParams | None = None, first_index: int = 0
               ) -> list[Motion]:
        """``n`` new takes of ``seconds`` (default 10) or ``frames`` frames each.

        Args:
            seed: character ``i`` draws from its own stream, seeded by ``(seed, first_index +
                i)``: the same seed gives the same walks bit for bit, and a character does not
                depend on how many were drawn with it.
            plan: a :class:`FootPlan` for every character or one per character: it fixes the
                phase timeline, the root path and, with ``refine``, where the feet land.
            refine: run the §3.2.2 refinement (default plan: each sample's own timeline,
                its feet pinned to the floor where it put them). Footfalls that miss their
                targets by more than ``refine_params.miss`` are reported with a warning;
                :meth:`synthesize` returns the full report.
            first_index: index of the first character (to regenerate character ``k`` of a
                crowd alone: ``sample(1, seed=seed, first_index=k)``).

        Each take without a plan starts at the origin heading along +Z.
        """
        syn = self.synthesize(n, seconds, frames, seed, plan, refine, refine_params, progress,
                              first_index)
        if syn.refinement is not None:
            missed = [(b, f) for b, ff in enumerate(syn.refinement.missed()) for f in ff]
            if missed:
                warnings.warn(
                    f"{len(missed)} footfall(s) missed their targets: " + "; ".join(
                        f"character {first_index + b} footfall {f.index} ({f.foot}, frames "
                        f"{f.start}..{f.end}) by {f.max_mm:.1f} mm" for b, f in missed[:10]),
                    stacklevel=2)
        return syn.motions

    def synthesize(self, n: int = 1, seconds: float | None = None, frames: int | None = None,
                   seed: int | torch.Generator = 0,
                   plan: FootPlan | Sequence[FootPlan] | None = None, refine: bool = False,
                   refine_params: RefineParams | None = None, progress: bool = False,
                   first_index: int = 0, log=None) -> Synthesis:
        """Like :meth:`sample`, returning the whole :class:`Synthesis`: raw and refined takes,
        bands, timeline, plans and the refinement report (per footfall errors, per-step
        terms in ``refinement.history``; ``log`` is called with each step's terms)."""
        self._require_fitted()
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise StyleModelError(f"n must be a whole number ≥ 1, got {n!r}")
        if not isinstance(first_index, int) or first_index < 0:
            raise StyleModelError(f"first_index must be a whole number ≥ 0, got {first_index!r}")
        T = None if plan is not None and seconds is None and frames is None else \
            self._frames(seconds, frames)
        check_size(n, T or (plan.frames if isinstance(plan, FootPlan) else
                            (plan[0].frames if plan else 1)), self.bands, self.spec_.num_dofs)
        return synthesize(self, n, T, seed, plan, refine, refine_params, progress,
                          first_index, log)

    def plan(self, kind: str = "straight", steps: int | None = None, seed: int = 0,
             seconds: float | None = None, **options) -> FootPlan:
        """A foot plan in this style: ``"straight"``, ``"circle"`` (``radius=``) or
        ``"in-place"``; ``steps`` footfalls (default 12, or as many as fill ``seconds``, to
        which the plan is then cut); step length, width and cadence (``step_length``,
        ``step_width``, ``cadence``) default to the style's own, drawn per step from its
        spread with ``seed``."""
        self._require_fitted()
        return build_plan(self, kind, steps, seed, seconds, **options)

    @property
    def gait_(self) -> GaitStats:
        """Gait statistics of the fitted takes (step length, width, time, ...)."""
        self._require_fitted()
        cache = self.__dict__.setdefault("_derived", {})
        if "gait" not in cache:
            cache["gait"] = model_gait(self)
        return cache["gait"]

    def refine_problem(self, window: int = 4) -> RefineProblem:
        """The refinement tables (feet, DOF groups, soft-term densities with a ±``window``
        frame window), built once per window and kept with the model."""
        self._require_fitted()
        cache = self.__dict__.setdefault("_derived", {})
        key = ("refine", int(window))
        if key not in cache:
            cache[key] = refine_problem(self, window)
        return cache[key]

    def to_motions(self, bands: torch.Tensor, prefix: str = "sample") -> list[Motion]:
        """Motions from sampled bands ``(n, K, T, D)`` (or tables ``(n, T, D)``)."""
        self._require_fitted()
        tables = (bands.sum(1) if bands.ndim == 4 else bands).double()
        return [self.spec_.decode(tables[i], self.fps, scale=self.scale_,
                                  name=f"{prefix}_{i:03d}") for i in range(tables.shape[0])]

    def _frames(self, seconds: float | None, frames: int | None) -> int:
        if seconds is not None and frames is not None:
            raise StyleModelError("give seconds or frames, not both")
        if frames is None:
            secs = 10.0 if seconds is None else float(seconds)
            if not secs > 0:
                raise StyleModelError(f"seconds must be positive, got {seconds}")
            frames = int(round(secs * self.fps))
        if int(frames) < 1:
            raise StyleModelError(f"frames must be at least 1, got {frames}")
        return int(frames)

    # ------------------------------------------------------------- save/load
    def save(self, path: str | os.PathLike) -> Path:
        """One file holding the analysis; loading it needs no source BVH."""
        self._require_fitted()
        state = {
            "format": FORMAT, "version": FORMAT_VERSION, "params": self.get_params(),
            "spec": self.spec_.to_dict(), "take_names": list(self.take_names_),
            "floors": list(self.floors_),
            "scale": self.scale_, "bands": [b.clone() for b in self.band_takes_],
            "labels": [torch.as_tensor(lab) for lab in self.labels_],
        }
        target = Path(path)
        if target.is_dir():
            raise StyleModelError(f"{target} is a folder: give a file name such as "
                                  f"{target / 'style.pt'}")
        payload = _wrap(state)
        return atomic_write(target, lambda tmp: torch.save(payload, tmp))

    @classmethod
    def load(cls, path: str | os.PathLike) -> StyleModel:
        """A model saved with :meth:`save`. Raises ``StyleModelError`` for other files."""
        p = Path(path)
        if not p.is_file():
            raise StyleModelError(f"{p}: no such style model file")
        try:
            state = torch.load(p, map_location="cpu", weights_only=True)
        except Exception as e:  # torch raises many kinds for foreign or damaged files
            raise StyleModelError(f"{p}: not a torchtexture style model (cannot be read: "
                                  f"{type(e).__name__})") from None
        if not isinstance(state, dict) or state.get("format") != FORMAT:
            raise StyleModelError(f"{p}: not a torchtexture style model (no "
                                  f"'{FORMAT}' header)")
        if state.get("version") not in (1, 2, 3, FORMAT_VERSION):
            raise StyleModelError(f"{p}: style model format version {state.get('version')!r} "
                                  f"is not supported (this torchtexture reads 1 to "
                                  f"{FORMAT_VERSION}): save it again with this version")
        if state["version"] >= 2:
            state = _unwrap(p, state)
        try:
            # files from before ``floor`` were fitted on the takes as recorded
            if "floor" not in state["params"]:
                warnings.warn(f"{p}: a style model from before takes were put on their floor: "
                              "its walks stand where its takes' feet stood (CMU: 6-8 mm above "
                              "y = 0, so refinement straightens the stance leg); fit it again "
                              "for walks on the floor", stacklevel=2)
            # files from before ``band_reach`` drew their bands unfiltered: so they still do
            # (a crowd manifest's regenerate command gives the same walker)
            model = cls(**{"floor": 0.0, "band_reach": None, **state["params"]})
            model._check_params()
            model.spec_ = FeatureSpec.from_dict(state["spec"])
            model.take_names_ = list(state["take_names"])
            model.floors_ = [float(f) for f in state.get("floors", [0.0] * len(
                model.take_names_))]
            model.scale_ = float(state["scale"])
            model.band_takes_ = list(state["bands"])
            model.labels_ = [lab.numpy() for lab in state["labels"]]
            if not all(torch.isfinite(b).all() for b in model.band_takes_):
                raise StyleModelError("its bands hold NaN or infinite values")
            model._build()
        except StyleModelError as e:
            raise StyleModelError(f"{p}: damaged style model ({e})") from None
        except (KeyError, TypeError, ValueError, IndexError, RuntimeError) as e:
            raise StyleModelError(f"{p}: damaged style model ({type(e).__name__}: {e})") from None
        return model

    def __repr__(self) -> str:
        p = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items()
                      if k in ("bands", "order", "sigma_scale", "fps"))
        if not self.is_fitted:
            return f"StyleModel({p}, not fitted)"
        frames = sum(b.shape[1] for b in self.band_takes_)
        phases = ", ".join(PHASE_NAMES[lab] for lab in self.phase_model_.labels)
        return (f"StyleModel({p}; fitted on {len(self.take_names_)} take(s) "
                f"[{', '.join(self.take_names_)}], {frames} frames, {self.spec_.num_dofs} DOFs "
                f"in {len(self.levels_)} levels, phases: {phases})")


def _check_floor(floor) -> None:
    """``floor`` is ``"auto"`` or a finite height in metres (not a bool)."""
    if isinstance(floor, str) and floor == "auto":
        return
    if isinstance(floor, numbers.Real) and not isinstance(floor, bool) \
            and math.isfinite(float(floor)):
        return
    raise StyleModelError(f"floor must be 'auto' or a height in metres, got {floor!r}")


def _wrap(state: dict) -> dict:
    """The saved form: the state serialised, with its SHA-256, so damage is found on load."""
    buf = io.BytesIO()
    torch.save(state, buf)
    payload = buf.getvalue()
    return {"format": FORMAT, "version": FORMAT_VERSION,
            "sha256": hashlib.sha256(payload).hexdigest(),
            "payload": torch.frombuffer(bytearray(payload), dtype=torch.uint8)}


def _unwrap(path: Path, saved: dict) -> dict:
    """The state of a saved model; ``StyleModelError`` if its bytes do not match the SHA-256."""
    payload = saved.get("payload")
    payload = payload.numpy().tobytes() if isinstance(payload, torch.Tensor) else None
    if payload is None or hashlib.sha256(payload).hexdigest() != saved.get("sha256"):
        raise StyleModelError(f"{path}: damaged style model (its checksum does not match: the "
                              "file was changed or cut after it was saved); fit it again")
    try:
        state = torch.load(io.BytesIO(payload), map_location="cpu", weights_only=True)
    except Exception as e:  # the checksum matched, so this is a file written by another tool
        raise StyleModelError(f"{path}: damaged style model (cannot be read: "
                              f"{type(e).__name__})") from None
    if not isinstance(state, dict):
        raise StyleModelError(f"{path}: damaged style model (no state inside)")
    return state


MAX_SAMPLE_BYTES = 8 * 2**30


def check_size(n: int, frames: int, bands: int, dofs: int) -> None:
    """Refuse a request whose band tensor alone would not fit in memory (8 GiB)."""
    need = 4 * n * frames * bands * dofs
    if need > MAX_SAMPLE_BYTES:
        raise StyleModelError(
            f"{n} character(s) × {frames} frames would need {need / 2**30:.1f} GiB for the "
            f"sampled bands (limit {MAX_SAMPLE_BYTES / 2**30:.0f} GiB): sample fewer characters "
            "or shorter takes at a time")


def merge_rare_phases(label_takes: Sequence[np.ndarray], min_frames: int) -> list[np.ndarray]:
    """Per-take labels where every phase with fewer than ``min_frames`` frames over all takes
    is merged into the nearest run, before it or else after it, of a phase that has enough.

    A phase seen for a frame or two cannot support a conditional density; when no phase has
    enough frames, every frame gets the most common phase.
    """
    flat = np.concatenate([np.asarray(lab) for lab in label_takes])
    values, counts = np.unique(flat, return_counts=True)
    keep = {int(v) for v, c in zip(values, counts, strict=True) if c >= min_frames}
    commonest = int(values[np.argmax(counts)])
    if not keep:
        return [np.full_like(lab, commonest) for lab in label_takes]
    out = []
    for lab in label_takes:
        lab = np.asarray(lab).copy()
        segs = label_segments(lab)
        kept = [k for k, (v, _, _) in enumerate(segs) if v in keep]
        for k, (v, s, e) in enumerate(segs):
            if v in keep:
                continue
            before = [j for j in kept if j < k]
            lab[s:e] = segs[before[-1] if before else kept[0]][0] if kept else commonest
        out.append(lab)
    return out
