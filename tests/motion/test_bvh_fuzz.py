"""Fuzzing the BVH reader: every input ends in a ``Motion`` or a ``BVHError`` naming the file
and a line — never another exception, never a hang, never memory beyond ~10× the file.

CI runs a fixed, derandomised set of examples (``FUZZ_EXAMPLES``, default 1500 per strategy).
The long run: ``TORCHTEXTURE_FUZZ_EXAMPLES=50000 python -m pytest -m fuzz tests/motion``.
"""

from __future__ import annotations

import os
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from synthetic import walker

from torchtexture import BVHError, Motion, read_bvh
from torchtexture.data import cmu_take
from torchtexture.motion.bvh import format_bvh

CI_EXAMPLES = int(os.environ.get("TORCHTEXTURE_FUZZ_CI_EXAMPLES", "1500"))
LONG_EXAMPLES = int(os.environ.get("TORCHTEXTURE_FUZZ_EXAMPLES", "20000"))
MEMORY_FACTOR = 10  # peak traced memory ≤ 10 × file size + a fixed allowance
MEMORY_ALLOWANCE = 4 * 2**20  # numpy/torch bookkeeping of a tiny take, bytes


def _synthetic_text() -> bytes:
    sk = walker()
    rng = np.random.default_rng(0)
    ch = rng.uniform(-40, 40, (4, sk.num_channels))
    return format_bvh(Motion(sk, ch, fps=30.0, scale=0.01, name="w")).encode()


def _real_text() -> bytes:
    """35_01's hierarchy and its first 6 frames (Frames: fixed to match)."""
    text = cmu_take("35_01").read_text()
    head, motion = text.split("MOTION", 1)
    rows = [r for r in motion.splitlines() if r.strip()][2:8]
    return (head + "MOTION\nFrames: 6\nFrame Time: 0.0083333\n" + "\n".join(rows) + "\n").encode()


SEEDS = [_synthetic_text(), _real_text()]
SPECIAL_NUMBERS = [b"nan", b"NaN", b"inf", b"-inf", b"1e309", b"-1e308", b"1e-320", b"0x10",
                   b"1e308", b"-0", b"99999999999999999999999", b"1_000", b"\xc2\xb2", b"",
                   b"1.2.3", b"+5", b".5", b"5.", b"-" * 3, b"9" * 5000]
SNIPPETS = [b"{", b"}", b"}}", b"{ {", b"End Site", b"JOINT", b"JOINT extra", b"ROOT again",
            b"OFFSET 0 0 0", b"CHANNELS 0", b"CHANNELS 3 Xrotation Xrotation Yrotation",
            b"CHANNELS 99999999999999 Xrotation", b"MOTION", b"Frames: 2", b"Frame Time: 0",
            b"HIERARCHY", b"FOOBAR 1 2 3", b"\t", b"\xef\xbb\xbf", b"\x00\x01\x02",
            b"\xff\xfe", b"JOINT \xc3\xa9l\xc3\xa9ment", b"JOINT \xe2\x98\x83\xf0\x9f\x9a\xb6",
            b"x" * 100_000, b" ".join([b"0"] * 20_000)]


@st.composite
def mutated(draw: st.DrawFn) -> bytes:
    """A seed BVH with one to four random mutations."""
    data = draw(st.sampled_from(SEEDS))
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.integers(0, 10))
        lines = data.split(b"\n")
        if op == 0:  # truncate at any byte
            data = data[:draw(st.integers(0, len(data)))]
        elif op == 1:  # flip a byte
            i = draw(st.integers(0, max(len(data) - 1, 0)))
            data = data[:i] + bytes([draw(st.integers(0, 255))]) + data[i + 1:]
        elif op == 2:  # insert bytes
            i = draw(st.integers(0, len(data)))
            data = data[:i] + draw(st.binary(min_size=1, max_size=8)) + data[i:]
        elif op == 3:  # delete a line
            del lines[draw(st.integers(0, len(lines) - 1))]
            data = b"\n".join(lines)
        elif op == 4:  # duplicate a line
            i = draw(st.integers(0, len(lines) - 1))
            lines.insert(i, lines[i])
            data = b"\n".join(lines)
        elif op == 5:  # a number replaced by a strange one
            i = draw(st.integers(0, len(lines) - 1))
            toks = lines[i].split()
            if toks:
                k = draw(st.integers(0, len(toks) - 1))
                toks[k] = draw(st.sampled_from(SPECIAL_NUMBERS))
                lines[i] = b" ".join(toks)
            data = b"\n".join(lines)
        elif op == 6:  # a line inserted: braces, keywords, names, long lines
            lines.insert(draw(st.integers(0, len(lines))), draw(st.sampled_from(SNIPPETS)))
            data = b"\n".join(lines)
        elif op == 7:  # line ends: LF, CRLF, CR mixes
            ends = draw(st.lists(st.sampled_from([b"\n", b"\r\n", b"\r", b"\n\n", b"\r\r\n"]),
                                 min_size=1, max_size=4))
            data = b"".join(line + ends[k % len(ends)] for k, line in enumerate(lines))
        elif op == 8:  # tabs and spaces for whitespace
            data = data.replace(b" ", draw(st.sampled_from([b"\t", b"  ", b" \t", b"\x0b"])))
        elif op == 9:  # BOM
            data = b"\xef\xbb\xbf" + data
        else:  # a joint renamed: non-ASCII or duplicate
            name = draw(st.sampled_from([b"h\xc3\xbcfte", b"\xe8\x85\xb0", b"Hips", b"LeftLeg",
                                         b"a b c", b"\xff\xfe", b"{", b"End"]))
            idx = [k for k, line in enumerate(lines) if line.strip().startswith(b"JOINT")]
            if idx:
                k = draw(st.sampled_from(idx))
                lines[k] = lines[k].split(b"JOINT")[0] + b"JOINT " + name
            data = b"\n".join(lines)
    return data


def check_reader(path: Path, data: bytes, max_seconds: float = 1.0) -> Motion | BVHError:
    """Read ``data`` from ``path``: a Motion, or a BVHError naming the file and a line."""
    path.write_bytes(data)
    n_lines = data.count(b"\n") + data.count(b"\r") - data.count(b"\r\n") + 1
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        result: Motion | BVHError = read_bvh(path)
    except BVHError as e:
        result = e
    finally:
        seconds = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert seconds < max_seconds, f"{seconds:.2f} s for {len(data)} bytes"
    assert peak <= MEMORY_FACTOR * len(data) + MEMORY_ALLOWANCE, (peak, len(data))
    if isinstance(result, BVHError):
        assert result.path == str(path) and str(path) in str(result)
        assert 0 <= result.line <= n_lines, (result.line, n_lines, str(result))
        blank = not data.removeprefix(b"\xef\xbb\xbf").strip()  # line 0: the whole file
        assert result.line > 0 or blank or "UTF-16" in str(result), str(result)
    else:
        assert result.num_frames >= 1 and np.isfinite(result.channels).all()
    return result


@pytest.fixture(scope="module")
def fuzz_path(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz") / "case.bvh"


CI = settings(max_examples=CI_EXAMPLES, derandomize=True, deadline=1000, database=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture,
                                     HealthCheck.too_slow, HealthCheck.data_too_large])
LONG = settings(CI, max_examples=LONG_EXAMPLES, derandomize=False)


def test_seeds_read(fuzz_path):
    for seed in SEEDS:
        assert isinstance(check_reader(fuzz_path, seed), Motion)


@CI
@given(data=mutated())
def test_fuzz_mutations(fuzz_path, data):
    check_reader(fuzz_path, data)


@CI
@given(data=st.binary(max_size=2000))
def test_fuzz_binary_garbage(fuzz_path, data):
    check_reader(fuzz_path, data)


@pytest.mark.fuzz
@LONG
@given(data=mutated())
def test_fuzz_mutations_long(fuzz_path, data):
    check_reader(fuzz_path, data)


# --------------------------------------------------------------------------- named cases
_HEAD = ("HIERARCHY\nROOT Hips\n{\n\tOFFSET 0 0 0\n\tCHANNELS 6 Xposition Yposition Zposition "
         "Zrotation Yrotation Xrotation\n")


def _deep(n: int) -> bytes:
    joints = "".join(f"JOINT j{i}\n{{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n"
                     for i in range(n))
    row = " ".join(["0.5"] * (6 + 3 * n))
    return (_HEAD + joints + "}\n" * (n + 1) + f"MOTION\nFrames: 2\nFrame Time: 0.01\n{row}\n"
            f"{row}\n").encode()


def _one(body: str = "", row: str = "0 0 0 0 0 0", frames: int = 1, head: str = _HEAD) -> bytes:
    return (head + body + f"}}\nMOTION\nFrames: {frames}\nFrame Time: 0.0333333\n"
            + (row + "\n") * frames).encode()


_CHILD = "\tJOINT {name}\n\t{{\n\t\tOFFSET 0 -1 0\n\t\tCHANNELS {n} {ch}\n{inner}\t}}\n"
NAMED = {
    # name: (file bytes, None for a Motion or words of the BVHError)
    "deep hierarchy, 1000 joints": (_deep(1000), None),
    "very long line": (_one(row=" ".join(["0"] * 6) + " " * 1_000_000), None),
    "BOM": (b"\xef\xbb\xbf" + _one(), None),
    "CR only": (_one(frames=3).replace(b"\n", b"\r"), None),
    "CR / LF / CRLF mixed": (b"".join(line + [b"\n", b"\r\n", b"\r"][k % 3] for k, line in
                                      enumerate(_one(frames=3).split(b"\n"))), None),
    "tabs": (_one().replace(b" ", b"\t"), None),
    "non-ASCII joint name": (_one(_CHILD.format(name="Hüfte_腰", n=3, inner="",
                                                ch="Zrotation Xrotation Yrotation"),
                                  row="0 " * 9), None),
    "Latin-1 joint name": (_one(_CHILD.format(name="H\xfcfte", n=3, inner="",
                                              ch="Zrotation Xrotation Yrotation"),
                                row="0 " * 9).replace("H\xfcfte".encode(), b"H\xfcfte"), None),
    "duplicate joint names": (_one(2 * _CHILD.format(name="Leg", n=3, inner="",
                                                     ch="Zrotation Xrotation Yrotation"),
                                   row="0 " * 12), None),
    "joint with 0 channels": (_one(_CHILD.format(name="Fixed", n=0, ch="", inner=""),
                                   row="0 " * 6), None),
    "no channels at all": (_one(head=_HEAD.replace("CHANNELS 6 Xposition Yposition Zposition "
                                                   "Zrotation Yrotation Xrotation", "CHANNELS 0"),
                                row=""), "nothing to animate"),
    "End Site with children": (_one("\tEnd Site\n\t{\n\t\tOFFSET 0 1 0\n\t\tJOINT x\n\t\t{\n"
                                    "\t\t\tOFFSET 0 1 0\n\t\t}\n\t}\n"), "End Site cannot"),
    "repeated axis": (_one(head=_HEAD.replace("Yrotation", "Xrotation")), "lists Xrotation twice"),
    "Unicode digit count": (_one().replace(b"Frames: 1", "Frames: ²".encode()),
                            "expected a whole number"),
    "5000-digit frame count": (_one().replace(b"Frames: 1", b"Frames: " + b"9" * 5000),
                               "expected a whole number"),
    "denormal frame time": (_one().replace(b"0.0333333", b"1e-320"), "not a frame rate"),
    "frame time of a day": (_one().replace(b"0.0333333", b"86400"), "not a frame rate"),
    "huge numbers": (_one(row="1e300 " * 6), None),
    "tiny numbers": (_one(row="1e-300 " * 6), None),
    "negative offsets": (_one().replace(b"OFFSET 0 0 0", b"OFFSET -1e5 -3 -0"), None),
    "overflow": (_one(row="1e308 " * 6), "overflow"),
    "UTF-16": ("\ufeff".encode("utf-16-le") + _one().decode().encode("utf-16-le"), "UTF-16"),
    "unknown keyword": (_one("\tFOO bar\n"), "expected JOINT, End Site"),
    "missing brace": (_one().replace(b"}\n", b""), "MOTION found before every"),
    "extra brace": (_one().replace(b"}\n", b"}\n}\n"), "expected MOTION"),
}


@pytest.mark.parametrize("case", sorted(NAMED))
def test_named_hostile_inputs(case, tmp_path):
    data, words = NAMED[case]
    path = tmp_path / "case.bvh"
    scale = 1e10 if case == "overflow" else None  # metres per unit: 1e308 units overflow
    if scale is None:
        result = check_reader(path, data)
    else:
        path.write_bytes(data)
        try:
            result = read_bvh(path, scale=scale)
        except BVHError as e:
            result = e
    if words is None:
        assert isinstance(result, Motion), str(result)
    else:
        assert isinstance(result, BVHError) and words in str(result), str(result)


def test_names_survive(tmp_path):
    path = tmp_path / "names.bvh"
    m = check_reader(path, NAMED["non-ASCII joint name"][0])
    assert "Hüfte_腰" in m.skeleton.names
    m = check_reader(path, NAMED["Latin-1 joint name"][0])
    assert "Hüfte" in m.skeleton.names


def test_memory_of_a_big_file_of_tiny_numbers(tmp_path):
    """The worst ratio of numbers to bytes ('0 0 0 …'): still under 10× the file size."""
    rows = ("0 " * 6 + "\n") * 20_000
    data = _one().split(b"MOTION")[0] + f"MOTION\nFrames: 20000\nFrame Time: 0.01\n{rows}".encode()
    check_reader(tmp_path / "big.bvh", data, max_seconds=20.0)  # 260 kB: memory, not time
