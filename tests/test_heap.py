"""The C heap around the refinement's loop: freed large blocks are reused while it runs."""

import ctypes
import json
import subprocess
import sys
from pathlib import Path

import pytest

from torchtexture._heap import keep_freed_memory

# in a fresh interpreter (a process that has run other work may hold free heap that serves a
# large block anyway): page faults of allocating, touching and freeing a 40-MB tensor — over
# glibc's largest mmap threshold (32 MB) — three times before the block and four inside. (After
# it, a freed block may stay in the heap under the 64-MB trim threshold and serve the next one:
# what the exit restores is not observable this way.)
PROBE = """
import json, resource, torch
from torchtexture._heap import keep_freed_memory
def faults():
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    x = torch.ones(10 * 2**20)
    del x
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
plain = [faults() for _ in range(3)]
with keep_freed_memory():
    inside = [faults() for _ in range(4)]
print(json.dumps({"plain": plain, "inside": inside}))
"""


def _huge_pages_always() -> bool:
    """Transparent huge pages for every mapping: a fault per 2 MB, not per 4 kB."""
    try:
        text = Path("/sys/kernel/mm/transparent_hugepage/enabled").read_text()
    except OSError:
        return False
    return "[always]" in text


@pytest.mark.skipif(not sys.platform.startswith("linux")
                    or not hasattr(ctypes.CDLL(None), "mallopt") or _huge_pages_always(),
                    reason="needs glibc's mallopt and 4-kB page faults")
def test_a_freed_large_tensor_is_reused_only_inside_the_block() -> None:
    root = Path(__file__).resolve().parents[1]  # this checkout's package, not another's
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                         check=True, cwd=root, timeout=120)
    got = json.loads(out.stdout.strip().splitlines()[-1])
    pages = 40 * 2**20 // 4096
    assert min(got["plain"]) > pages // 2  # every time fresh pages: a fault per 4 kB
    # once the heap holds the block, it is reused (the first one or two may still be served
    # from fresh pages, depending on what the heap held before)
    assert min(got["inside"][1:]) < pages // 10


def test_the_block_runs_and_errors_pass_through() -> None:
    ran = []
    with pytest.raises(KeyError):
        with keep_freed_memory():
            ran.append(1)
            raise KeyError("x")
    with keep_freed_memory():
        ran.append(2)
    assert ran == [1, 2]
