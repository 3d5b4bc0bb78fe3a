"""Read and write BVH files.

Any joint names, any rotation channel order per joint, 3- and 6-channel joints, End Sites,
CRLF or LF line ends. Errors in a file raise :class:`BVHError` naming the file, the line and
what was expected. Writing goes to a temporary file in the target folder and is renamed into
place, so a failed write leaves nothing behind.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np

from .._files import atomic_write_text
from ..errors import BVHError
from .feet import find_feet
from .motion import Motion
from .skeleton import Skeleton, _parse_channel

CMU_SCALE = 0.0254 / 0.45  # metres per CMU unit
KNOWN_SCALES = {
    "metres": 1.0,
    "centimetres": 0.01,
    "millimetres": 0.001,
    "inches": 0.0254,
    "CMU units": CMU_SCALE,
}
_TYPICAL_LEG_M = 0.95  # hip-to-toe length of an adult, used to guess the unit


_EOL = re.compile(rb"\r\n|\r|\n")  # line ends: LF, CRLF or a lone CR (old Mac exporters)
_COUNT = re.compile(r"[0-9]{1,12}")  # a frame or channel count: ASCII digits, not absurdly long
_BOM = b"\xef\xbb\xbf"
MIN_FRAME_TIME = 1e-5  # s (100 kHz): anything shorter is a damaged header
MAX_FRAME_TIME = 3600.0  # s


class _Lines:
    """Line cursor over the file's bytes that remembers line numbers for error messages.

    Lines are cut lazily (no list of every line is held) at LF, CRLF or CR only, so line
    numbers are those an editor shows; each line is decoded as UTF-8, else Latin-1.
    """

    def __init__(self, path: str, data: bytes) -> None:
        self.path = path
        self.data = data[len(_BOM):] if data.startswith(_BOM) else data
        self.pos = 0  # byte offset of the next line
        self.i = 0  # 1-based number of the line last returned

    def error(self, msg: str, line: int | None = None) -> BVHError:
        return BVHError(self.path, self.i if line is None else line, msg)

    def next_line(self) -> str | None:
        """The next line as text, or ``None`` at the end of the file."""
        if self.pos >= len(self.data):
            return None
        m = _EOL.search(self.data, self.pos)
        end, nxt = (m.start(), m.end()) if m else (len(self.data), len(self.data))
        raw = self.data[self.pos:end]
        self.pos = nxt
        self.i += 1
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError:
            return raw.decode("latin-1")

    def remaining_lines(self) -> int:
        """How many lines are left (an upper bound on the frames still to come)."""
        d, p = self.data, self.pos
        return d.count(b"\n", p) + d.count(b"\r", p) - d.count(b"\r\n", p) + 1

    def next_tokens(self, expected: str) -> list[str]:
        """Tokens of the next non-blank line (1-based line number kept in ``self.i``)."""
        while (line := self.next_line()) is not None:
            toks = line.split()
            if toks:
                return toks
        raise BVHError(self.path, self.i, f"file ends early: expected {expected}")


def _count(lines: _Lines, tok: str, what: str) -> int:
    """A whole number written in ASCII digits (``Frames:``, ``CHANNELS``)."""
    if not _COUNT.fullmatch(tok):
        raise lines.error(f"{what}: expected a whole number, found {tok[:40]!r}")
    return int(tok)


def _floats(lines: _Lines, toks: list[str], n: int, what: str) -> list[float]:
    if len(toks) != n:
        raise lines.error(f"{what}: expected {n} numbers, found {len(toks)}")
    try:
        vals = [float(t) for t in toks]
    except ValueError:
        bad = next(t for t in toks if not _is_float(t))
        raise lines.error(f"{what}: {bad!r} is not a number") from None
    if not all(math.isfinite(v) for v in vals):
        raise lines.error(f"{what}: NaN or infinite value")
    return vals


def _is_float(t: str) -> bool:
    try:
        float(t)
        return True
    except ValueError:
        return False


def _parse_hierarchy(lines: _Lines):
    toks = lines.next_tokens("HIERARCHY")
    if toks[0].upper() != "HIERARCHY":
        raise lines.error(f"expected HIERARCHY, found {toks[0]!r}")
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    chans: list[tuple[str, ...]] = []
    ends: list[bool] = []
    toks = lines.next_tokens("ROOT")
    if toks[0].upper() != "ROOT" or len(toks) < 2:
        raise lines.error("expected 'ROOT <name>'")
    stack: list[int] = []  # open joints

    def open_joint(name: str, end: bool) -> None:
        tok = lines.next_tokens("{")
        if tok != ["{"]:
            raise lines.error(f"expected '{{' after joint {name!r}, found {' '.join(tok)!r}")
        parent = stack[-1] if stack else -1
        j = len(names)
        names.append(name)
        parents.append(parent)
        off = lines.next_tokens("OFFSET")
        if off[0].upper() != "OFFSET":
            raise lines.error(f"expected OFFSET in joint {name!r}, found {off[0]!r}")
        offsets.append(_floats(lines, off[1:], 3, f"OFFSET of {name!r}"))
        if end:
            chans.append(())
        else:
            ch = lines.next_tokens("CHANNELS")
            if ch[0].upper() != "CHANNELS" or len(ch) < 2:
                raise lines.error(f"expected 'CHANNELS <n> ...' in joint {name!r}")
            n = _count(lines, ch[1], f"CHANNELS of {name!r}")
            if len(ch) - 2 != n:
                raise lines.error(f"CHANNELS of {name!r} says {n} channels but lists {len(ch) - 2}")
            seen = set()
            for c in ch[2:]:
                try:
                    parsed = _parse_channel(j, c)
                except ValueError as e:
                    raise lines.error(f"in joint {name!r}: {e}") from None
                if (parsed.kind, parsed.axis) in seen:
                    raise lines.error(f"joint {name!r} lists {c} twice: each axis may have one "
                                      "position and one rotation channel")
                seen.add((parsed.kind, parsed.axis))
            chans.append(tuple(ch[2:]))
        ends.append(end)
        stack.append(j)

    open_joint(" ".join(toks[1:]), False)
    while stack:
        toks = lines.next_tokens("JOINT, End Site or '}'")
        key = toks[0].upper()
        if key == "}":
            stack.pop()
        elif key == "JOINT" and len(toks) >= 2:
            if ends[stack[-1]]:
                raise lines.error("an End Site cannot have children")
            open_joint(" ".join(toks[1:]), False)
        elif key == "END":
            open_joint(f"{names[stack[-1]]}_End", True)
        elif key == "MOTION":
            raise lines.error("hierarchy is truncated: MOTION found before every '{' was closed")
        else:
            raise lines.error(f"expected JOINT, End Site or '}}', found {' '.join(toks)!r}")
    return names, parents, np.asarray(offsets), chans, ends


def _parse_motion(lines: _Lines, num_channels: int) -> tuple[np.ndarray, float]:
    toks = lines.next_tokens("MOTION")
    if toks[0].upper() != "MOTION":
        raise lines.error(f"expected MOTION after the hierarchy, found {' '.join(toks)!r}")
    toks = lines.next_tokens("'Frames: <n>'")
    if toks[0].lower() != "frames:" or len(toks) != 2:
        raise lines.error("expected 'Frames: <number of frames>'")
    n_frames = _count(lines, toks[1], "Frames")
    frames_line = lines.i
    if n_frames == 0:
        raise lines.error("the file has zero frames")
    toks = lines.next_tokens("'Frame Time: <seconds>'")
    if len(toks) != 3 or toks[0].lower() != "frame" or toks[1].lower() != "time:":
        raise lines.error("expected 'Frame Time: <seconds per frame>'")
    dt = _floats(lines, toks[2:], 1, "Frame Time")[0]
    if dt <= 0:
        raise lines.error(f"Frame Time must be positive, found {dt}")
    if not MIN_FRAME_TIME <= dt <= MAX_FRAME_TIME:
        raise lines.error(f"Frame Time {dt:g} s is not a frame rate a take can have (expected "
                          f"{MIN_FRAME_TIME:g} to {MAX_FRAME_TIME:g} s per frame)")
    if num_channels == 0:
        raise lines.error("no joint of the hierarchy has channels: there is nothing to animate")
    # Rows go straight into one array sized by the lines left (never by the header's count,
    # which may be damaged), so memory stays a small multiple of the file size.
    values = np.empty((min(n_frames, lines.remaining_lines()), num_channels))
    rows = 0
    first_data_line = lines.i + 1
    while (line := lines.next_line()) is not None:
        toks = line.split()
        if not toks:
            continue
        if rows == len(values):  # more rows than the header says: count them, then stop
            rows += 1 + sum(1 for rest in iter(lines.next_line, None) if rest.strip())
            break
        values[rows] = _floats(lines, toks, num_channels, f"frame {rows}")
        rows += 1
    if rows != n_frames:
        raise BVHError(lines.path, frames_line,
                       f"'Frames: {n_frames}' but the file has {rows} frames of data "
                       f"(from line {first_data_line})")
    return values, 1.0 / dt


def detect_scale(skeleton_units: Skeleton) -> tuple[float, str]:
    """Guess metres per file unit from the leg length of a skeleton in file units.

    Returns ``(scale, unit name)``; the unit is the one that makes hip-to-toe length closest
    to an adult's (about 0.95 m). Falls back to the rest-pose height (about 1.7 m) when no leg
    is found.
    """
    try:
        feet = find_feet(skeleton_units)
        lengths = []
        for foot in feet.values():
            chain = skeleton_units.chain(foot.toe)
            # Leg = from the first joint below the root-most branch point to the toe.
            lengths.append(sum(np.linalg.norm(skeleton_units.offsets[j]) for j in chain[1:]))
        size, typical = float(np.mean(lengths)), _TYPICAL_LEG_M
    except ValueError:
        size, typical = float(np.ptp(skeleton_units.rest_positions()[:, 1])), 1.7
    if size <= 0:
        return 1.0, "metres"
    name = min(KNOWN_SCALES, key=lambda k: abs(math.log(size * KNOWN_SCALES[k] / typical)))
    return KNOWN_SCALES[name], name


def read_bvh(path: str | os.PathLike, scale: float | None = None,
             skip_first_frame: bool = False) -> Motion:
    """Read a BVH file into a :class:`Motion` in metres.

    Args:
        path: the ``.bvh`` file.
        scale: metres per file unit; ``None`` detects it from the leg length (CMU files:
            ``0.0254 / 0.45``).
        skip_first_frame: drop frame 0 (a reference pose in some CMU takes).

    Raises:
        BVHError: the file is malformed (names file, line and what was expected).
    """
    p = str(path)
    try:
        data = Path(p).read_bytes()
    except OSError as e:
        raise BVHError(p, 0, f"cannot read the file: {e.strerror or e}") from None
    if data[:2] in (b"\xff\xfe", b"\xfe\xff"):
        raise BVHError(p, 0, "the file is UTF-16 text: save it as UTF-8 or ASCII")
    lines = _Lines(p, data)
    del data
    names, parents, offsets, chans, ends = _parse_hierarchy(lines)
    n_ch = sum(len(c) for c in chans)
    values, fps = _parse_motion(lines, n_ch)
    end_line = lines.i
    del lines  # the file's bytes: peak memory is the channel table, twice
    raw = Skeleton(tuple(names), tuple(parents), offsets, tuple(chans), tuple(ends))
    if scale is None:
        scale, _ = detect_scale(raw)
    if not (scale > 0 and math.isfinite(scale)):
        raise ValueError(f"scale must be positive metres per file unit, got {scale}")
    skel = Skeleton(tuple(names), tuple(parents), offsets * scale, tuple(chans), tuple(ends))
    pos_cols = [i for i, c in enumerate(skel.channels) if c.kind == "position"]
    with np.errstate(over="ignore"):
        values[:, pos_cols] *= scale
    if not (np.isfinite(skel.offsets).all() and np.isfinite(values[:, pos_cols]).all()):
        raise BVHError(p, end_line, f"offsets or positions overflow when scaled by {scale:g} m "
                                    "per unit: the numbers are too large for a take")
    motion = Motion(skel, values, fps=fps, scale=float(scale), name=Path(p).stem)
    del values
    if skip_first_frame:
        motion = motion.drop_first_frame()
    return motion


def format_bvh(motion: Motion) -> str:
    """The BVH text of ``motion`` in its source units (``motion.scale`` metres per unit)."""
    sk = motion.skeleton
    s = motion.scale
    out = ["HIERARCHY"]
    children: dict[int, list[int]] = {j: [] for j in range(sk.num_joints)}
    for j, parent in enumerate(sk.parents):
        if parent >= 0:
            children[parent].append(j)

    # decimals of lengths: at least 6, and enough for 0.1 µm whatever the unit
    dp = max(6, math.ceil(math.log10(s / 1e-7))) if s > 0 else 6
    # Depth-first without recursion: hierarchies may be deeper than Python's stack.
    stack: list[tuple[int, int, bool]] = [(0, 0, True)]  # (joint, depth, opening)
    while stack:
        j, indent, opening = stack.pop()
        tab = "\t" * indent
        if not opening:
            out.append(f"{tab}}}")
            continue
        if sk.is_end_site[j]:
            out.append(f"{tab}End Site")
        else:
            out.append(f"{tab}{'ROOT' if j == 0 else 'JOINT'} {sk.names[j]}")
        out.append(f"{tab}{{")
        o = sk.offsets[j] / s
        out.append(f"{tab}\tOFFSET {o[0]:.{dp}f} {o[1]:.{dp}f} {o[2]:.{dp}f}")
        if not sk.is_end_site[j]:
            ch = sk.joint_channels[j]
            out.append(f"{tab}\tCHANNELS {len(ch)} {' '.join(ch)}")
        stack.append((j, indent, False))
        stack.extend((k, indent + 1, True) for k in reversed(children[j]))

    vals = motion.channels.copy()
    pos_cols = [i for i, c in enumerate(sk.channels) if c.kind == "position"]
    vals[:, pos_cols] /= s
    out.append("MOTION")
    out.append(f"Frames: {motion.num_frames}")
    out.append(f"Frame Time: {1.0 / motion.fps:.8f}")
    fmt = [f"{{:.{dp if c.kind == 'position' else 6}f}}" for c in sk.channels]
    out.extend(" ".join(f.format(v) for f, v in zip(fmt, row, strict=True)) for row in vals)
    return "\n".join(out) + "\n"


def write_bvh(motion: Motion, path: str | os.PathLike) -> Path:
    """Write ``motion`` as BVH, keeping every joint's channel order and End Sites.

    The file is written to a temporary name beside ``path`` and renamed, so a failure leaves
    no half-written file.
    """
    return atomic_write_text(path, format_bvh(motion))
