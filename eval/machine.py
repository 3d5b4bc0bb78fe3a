"""What machine a speed figure was measured on: one line for the benchmarks' tables.

The same code ran 100 characters × 10 s in 28–30 s on one 2-core machine and in 46 s on
another (an AMD EPYC with AVX2): a time means little without the processor it was taken on.
"cores" counts the logical CPUs this process may run on.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path

import torch


def cpu_name() -> str:
    """The processor's model name (``/proc/cpuinfo`` on Linux), else what ``platform`` says."""
    info = Path("/proc/cpuinfo")
    if info.exists():
        for line in info.read_text(errors="replace").splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine() or "unknown processor"


def describe() -> str:
    """``"AMD EPYC, 2 cores (AVX2), torch 2.13.0+cpu with 2 threads"``."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    cap = torch.backends.cpu.get_cpu_capability()
    return (f"{cpu_name()}, {cores} cores ({cap}), torch {torch.__version__} with "
            f"{torch.get_num_threads()} threads")


if __name__ == "__main__":
    print(describe())
