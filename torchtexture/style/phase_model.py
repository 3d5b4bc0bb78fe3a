"""Phase timing drawn from the data: which phase follows which, and for how long.

Fitted on the per-frame phase labels of the takes: a Markov chain over phase *segments*
(label → next label, counted in the data) and, per label, the observed durations of its
complete segments. A sampled timeline picks a start label, then for each segment draws a
duration from that label's own durations and a successor from the counts, so steps differ in
length and timing exactly as the actor's did.

A first-order chain does not bound how long a foot stays down: the funky walk's raw timelines
stood 2.5-3.4 s on one foot (its takes: at most 1.70 s) while the body walked on, and their
timeline plans then asked for landings 2 m from the standing foot. So once a foot has been
down as long as the takes' longest stance of that foot, no successor that keeps it down is
chosen (a bound on when a stance may go on, so a run can pass it by the one segment that
takes it there).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from ..analysis.phases import FOOT_LABELS, label_segments, mask_runs


@dataclass(frozen=True)
class PhaseModel:
    """Attributes:
        labels: ``(L,)`` phase labels present in the data.
        transitions: ``(L, L)`` counts of segment ``labels[a]`` followed by ``labels[b]``.
        durations: per label, observed segment lengths in frames.
        starts: ``(L,)`` counts of each label as a segment start (used for the first phase).
        max_down: per foot (``"left"``, ``"right"``), the longest run of frames the takes kept
            it down (runs cut by a take's ends included); ``None``: no bound.
    """

    labels: tuple[int, ...]
    transitions: np.ndarray
    durations: tuple[tuple[int, ...], ...]
    starts: np.ndarray
    max_down: dict[str, int] | None = None

    @classmethod
    def fit(cls, label_seqs: Sequence[np.ndarray]) -> PhaseModel:
        """From per-frame labels of each take ``[(T_i,), ...]``."""
        segs = [label_segments(np.asarray(s)) for s in label_seqs]
        labels = tuple(sorted({lab for ss in segs for lab, _, _ in ss}))
        pos = {lab: i for i, lab in enumerate(labels)}
        L = len(labels)
        trans = np.zeros((L, L))
        starts = np.zeros(L)
        complete: list[list[int]] = [[] for _ in range(L)]
        partial: list[list[int]] = [[] for _ in range(L)]
        for ss in segs:
            for k, (lab, s, e) in enumerate(ss):
                inner = 0 < k < len(ss) - 1
                (complete if inner else partial)[pos[lab]].append(e - s)
                starts[pos[lab]] += 1
                if k + 1 < len(ss):
                    trans[pos[lab], pos[ss[k + 1][0]]] += 1
        durations = tuple(tuple(c if c else p) for c, p in zip(complete, partial, strict=True))
        max_down = {side: max((b - a for seq in label_seqs
                               for a, b in mask_runs(np.isin(np.asarray(seq), down))),
                              default=0) for side, down in FOOT_LABELS.items()}
        return cls(labels, trans, durations, starts, max_down)

    @property
    def typical_durations(self) -> dict[int, float]:
        """Median observed run length (frames) of each label."""
        return {lab: float(np.median(d)) for lab, d in zip(self.labels, self.durations,
                                                           strict=True)}

    def timeline(self, n: int, frames: int, generator: torch.Generator
                 ) -> tuple[torch.Tensor, torch.Tensor]:
        """Phase label and progress through the phase of every frame for ``n`` characters.

        Each timeline starts at the beginning of a phase drawn like the data's segments; each
        run's duration is drawn from that phase's observed durations; the successor from the
        observed transitions (never the same phase again: that would only lengthen the run),
        but not one that keeps a foot down that has been down ``max_down`` frames or more
        (unless every successor would).

        Returns:
            labels ``(n, frames)`` int64 and progress ``(n, frames)`` float64 in ``(0, 1)``,
            measured against each run's planned length (also for the run the end cuts).
        """
        L = len(self.labels)
        labels = torch.empty(n, frames, dtype=torch.int64)
        progress = torch.empty(n, frames, dtype=torch.float64)
        start_p = torch.as_tensor(self.starts / self.starts.sum())
        trans = torch.as_tensor(self.transitions).clone()
        for a in range(L):
            if trans[a].sum() == 0:  # never seen followed: any other phase, as often as it starts
                trans[a] = start_p
                trans[a, a] = 0.0
                if trans[a].sum() == 0:
                    trans[a, a] = 1.0  # a single phase
        trans = trans / trans.sum(1, keepdim=True)
        keeps = {side: torch.tensor([lab in down for lab in self.labels])
                 for side, down in FOOT_LABELS.items()}
        for b in range(n):
            cur = int(torch.multinomial(start_p, 1, generator=generator))
            t = 0
            down = dict.fromkeys(FOOT_LABELS, 0)  # frames each foot has been down until t
            while t < frames:
                d = self.durations[cur]
                k = int(torch.randint(len(d), (1,), generator=generator))
                length = max(1, int(d[k]))
                end = min(frames, t + length)
                labels[b, t:end] = self.labels[cur]
                progress[b, t:end] = (torch.arange(end - t, dtype=torch.float64) + 0.5) / length
                t += length
                p = trans[cur]
                if self.max_down is not None:
                    allowed = torch.ones(L, dtype=torch.bool)
                    for side in FOOT_LABELS:
                        down[side] = down[side] + length if keeps[side][cur] else 0
                        if down[side] >= self.max_down[side]:
                            allowed &= ~keeps[side]
                    if float(p[allowed].sum()) > 0:
                        p = torch.where(allowed, p, torch.zeros_like(p))
                cur = int(torch.multinomial(p, 1, generator=generator))
        return labels, progress

    def sample(self, n: int, frames: int, generator: torch.Generator) -> torch.Tensor:
        """Phase label of every frame for ``n`` characters, ``(n, frames)`` int64."""
        return self.timeline(n, frames, generator)[0]

    def to_dict(self) -> dict:
        return {"labels": list(self.labels), "transitions": self.transitions.tolist(),
                "durations": [list(d) for d in self.durations], "starts": self.starts.tolist(),
                "max_down": None if self.max_down is None else dict(self.max_down)}

    @classmethod
    def from_dict(cls, d: dict) -> PhaseModel:
        """The inverse of :meth:`to_dict`; a dict without ``max_down`` (from before it) gives
        no bound (``StyleModel`` refits its phase model from the saved labels instead)."""
        return cls(tuple(int(x) for x in d["labels"]), np.asarray(d["transitions"], float),
                   tuple(tuple(int(x) for x in dd) for dd in d["durations"]),
                   np.asarray(d["starts"], float),
                   None if d.get("max_down") is None else {
                       str(k): int(v) for k, v in d["max_down"].items()})
