"""Phase timing drawn from the data: which phase follows which, and for how long.

Fitted on the per-frame phase labels of the takes: a Markov chain over phase *segments*
(label → next label, counted in the data) and, per label, the observed durations of its
complete segments. A sampled timeline picks a start label, then for each segment draws a
duration from that label's own durations and a successor from the counts, so steps differ in
length and timing exactly as the actor's did.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from ..analysis.phases import label_segments


@dataclass(frozen=True)
class PhaseModel:
    """Attributes:
        labels: ``(L,)`` phase labels present in the data.
        transitions: ``(L, L)`` counts of segment ``labels[a]`` followed by ``labels[b]``.
        durations: per label, observed segment lengths in frames.
        starts: ``(L,)`` counts of each label as a segment start (used for the first phase).
    """

    labels: tuple[int, ...]
    transitions: np.ndarray
    durations: tuple[tuple[int, ...], ...]
    starts: np.ndarray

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
        return cls(labels, trans, durations, starts)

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
        observed transitions (never the same phase again: that would only lengthen the run).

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
        for b in range(n):
            cur = int(torch.multinomial(start_p, 1, generator=generator))
            t = 0
            while t < frames:
                d = self.durations[cur]
                k = int(torch.randint(len(d), (1,), generator=generator))
                length = max(1, int(d[k]))
                end = min(frames, t + length)
                labels[b, t:end] = self.labels[cur]
                progress[b, t:end] = (torch.arange(end - t, dtype=torch.float64) + 0.5) / length
                t += length
                cur = int(torch.multinomial(trans[cur], 1, generator=generator))
        return labels, progress

    def sample(self, n: int, frames: int, generator: torch.Generator) -> torch.Tensor:
        """Phase label of every frame for ``n`` characters, ``(n, frames)`` int64."""
        return self.timeline(n, frames, generator)[0]

    def to_dict(self) -> dict:
        return {"labels": list(self.labels), "transitions": self.transitions.tolist(),
                "durations": [list(d) for d in self.durations], "starts": self.starts.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> PhaseModel:
        return cls(tuple(int(x) for x in d["labels"]), np.asarray(d["transitions"], float),
                   tuple(tuple(int(x) for x in dd) for dd in d["durations"]),
                   np.asarray(d["starts"], float))
