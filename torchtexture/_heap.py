"""The C heap around the refinement's hot loop (glibc's ``mallopt``/``malloc_trim``; nothing
happens where the C library has neither).

The refinement allocates and frees the same few tensors of tens of MB on every step (at 100
characters × 10 s, a ``(B, T, K, D)`` float tensor is 36 MB). glibc serves blocks over its
mmap threshold (at most 32 MB) from fresh pages and gives freed heap tops back at once, so
each such tensor costs a page fault per 4 kB on first touch: about a tenth of a refinement
step. :func:`keep_freed_memory` makes the heap keep freed blocks for reuse while a loop
runs; when it ends, large blocks are mapped again, the thresholds are left where glibc's own
moving ones end (32 MB mmap, 64 MB trim), and the free pages are handed back.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable, Iterator
from contextlib import contextmanager

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
_M_MMAP_MAX = -4
_DEFAULT_MMAP_MAX = 65536
#: glibc's ceiling for its own moving mmap threshold on 64-bit systems, and the trim
#: threshold it sets with it (twice); setting any of these stops the moving, so afterwards
#: the heap is left where a process allocating large tensors would have moved it
_MMAP_THRESHOLD_MAX = 32 * 1024 * 1024
_KEEP_ALL = 2**31 - 1


def _libc_function(name: str) -> Callable[..., int] | None:
    try:
        return getattr(ctypes.CDLL(None), name)
    except (AttributeError, OSError, TypeError):
        return None


def give_back_free_memory() -> None:
    """Hand the C heap's free pages back to the system (``malloc_trim``)."""
    trim = _libc_function("malloc_trim")
    if trim is not None:
        trim(0)


@contextmanager
def keep_freed_memory() -> Iterator[None]:
    """While the block runs, large blocks come from the heap and freed memory stays in it
    (``M_MMAP_MAX = 0``, ``M_TRIM_THRESHOLD`` = 2 GB); afterwards blocks over 32 MB are
    mapped again (``M_MMAP_MAX`` back to 65536), the thresholds are left at 32 MB (mmap) and
    64 MB (trim) — where glibc's own moving thresholds end for such a process (setting them
    stops the moving; its 128-kB start would make every later large tensor page-fault) —
    and the free pages are handed back. Process-wide while it lasts: other threads'
    allocations are served the same way meanwhile."""
    mallopt = _libc_function("mallopt")
    if mallopt is None or not mallopt(_M_MMAP_MAX, 0):
        yield
        return
    mallopt(_M_TRIM_THRESHOLD, _KEEP_ALL)
    try:
        yield
    finally:
        mallopt(_M_MMAP_MAX, _DEFAULT_MMAP_MAX)
        mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_MAX)
        mallopt(_M_TRIM_THRESHOLD, 2 * _MMAP_THRESHOLD_MAX)
        give_back_free_memory()
