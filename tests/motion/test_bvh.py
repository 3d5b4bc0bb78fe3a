"""BVH read/write: round trips on the CMU takes, layouts, units and every bad-input case."""

from __future__ import annotations

import os

import numpy as np
import pytest

import torchtexture.motion.bvh as bvh_mod
from torchtexture import BVHError, read_bvh, write_bvh
from torchtexture.motion.bvh import CMU_SCALE

CMU_TAKES = ("35_01", "35_02", "131_01", "131_02")

# A small biped in centimetres with unusual channel orders, a 6-channel chest, 3 End Sites.
_HIERARCHY = """HIERARCHY
ROOT pelvis
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation
\tJOINT lhip
\t{

\t\tOFFSET 10 -5 0
\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\tJOINT lknee
\t\t{
\t\t\tOFFSET 0 -45 0
\t\t\tCHANNELS 3 Xrotation Zrotation Yrotation
\t\t\tJOINT lankle
\t\t\t{
\t\t\t\tOFFSET 0 -42 0
\t\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\t\tEnd Site
\t\t\t\t{
\t\t\t\t\tOFFSET 0 -5 12
\t\t\t\t}
\t\t\t}
\t\t}
\t}
\tJOINT rhip
\t{
\t\tOFFSET -10 -5 0
\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\tJOINT rknee
\t\t{
\t\t\tOFFSET 0 -45 0
\t\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\t\tJOINT rankle
\t\t\t{
\t\t\t\tOFFSET 0 -42 0
\t\t\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\t\t\tEnd Site
\t\t\t\t{
\t\t\t\t\tOFFSET 0 -5 12
\t\t\t\t}
\t\t\t}
\t\t}
\t}
\tJOINT Chest
\t{
\t\tOFFSET 0 20 0
\t\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 30 0
\t\t}
\t}
}
"""


def tiny_text(row1: str | None = None) -> str:
    """The tiny file: hierarchy, then MOTION with 3 frames; ``row1`` replaces frame 1."""
    rows = [
        "1 95 2 10 -5 170 1 2 3 -20 0 0 0 0 0 0 0 0 0 0 0 5 0 0 0 20 0 0 0 0",
        "2 95.5 3 12 -4 -175 1 2 3 -10 5 2 1 0 0 0 0 0 0 0 0 5 0 0 0 20 0 1 2 3",
        "3 96 4 14 -3 -165 1 2 3 0 7 3 2 1 0 0 0 0 0 0 0 5 0 0 0 20 0 1 2 3",
    ]
    if row1 is not None:
        rows[1] = row1
    return _HIERARCHY + "MOTION\nFrames: 3\nFrame Time: 0.0333333\n" + "\n".join(rows) + "\n"


TINY_BVH = tiny_text()


# --------------------------------------------------------------------------- round trips
@pytest.mark.parametrize("take", CMU_TAKES)
def test_cmu_round_trip(take, cmu_path, tmp_path):
    m = read_bvh(cmu_path(take))
    assert m.scale == pytest.approx(CMU_SCALE)
    assert m.fps == pytest.approx(120.0, rel=1e-4)
    out = write_bvh(m, tmp_path / f"{take}.bvh")
    m2 = read_bvh(out)
    assert m2.skeleton.names == m.skeleton.names
    assert m2.skeleton.parents == m.skeleton.parents
    assert m2.skeleton.joint_channels == m.skeleton.joint_channels
    assert m2.skeleton.is_end_site == m.skeleton.is_end_site
    assert np.array_equal(m2.skeleton.offsets, m.skeleton.offsets)  # offsets exactly
    assert m2.num_frames == m.num_frames
    assert m2.fps == pytest.approx(m.fps, rel=1e-6)
    # every channel to 1e-4 in the file's own units (degrees, CMU units)
    pos = [i for i, c in enumerate(m.skeleton.channels) if c.kind == "position"]
    a, b = m.channels.copy(), m2.channels.copy()
    a[:, pos] /= m.scale
    b[:, pos] /= m2.scale
    assert np.abs(a - b).max() < 1e-4


def test_cmu_values_match_file_text(cmu_path):
    """The first data row read equals the text of the file (positions scaled to metres)."""
    path = cmu_path("131_01")
    lines = path.read_text().splitlines()
    row = np.array([float(v) for v in lines[lines.index("Frame Time: .0083333") + 1].split()])
    m = read_bvh(path)
    pos = [i for i, c in enumerate(m.skeleton.channels) if c.kind == "position"]
    expect = row.copy()
    expect[pos] *= CMU_SCALE
    assert np.allclose(m.channels[0], expect, atol=1e-12)
    assert m.skeleton.names[:6] == ("Hips", "LHipJoint", "LeftHip", "LeftKnee", "LeftAnkle",
                                    "LeftToe")
    assert m.skeleton.is_end_site[6] and m.skeleton.names[6] == "LeftToe_End"


def test_layout_kept_and_rewritten(tmp_path):
    """Any channel order per joint, 3 and 6 channel joints, End Sites, written back as read."""
    src = tmp_path / "tiny.bvh"
    src.write_text(TINY_BVH)
    m = read_bvh(src, scale=0.01)
    sk = m.skeleton
    assert sk.joint_channels[0] == ("Xposition", "Yposition", "Zposition", "Yrotation",
                                    "Xrotation", "Zrotation")
    assert sk.rotation_order(0) == "YXZ"
    assert sk.rotation_order(sk.index("lknee")) == "XZY"
    assert len(sk.joint_channels[sk.index("Chest")]) == 6
    assert sum(sk.is_end_site) == 3
    assert m.num_frames == 3 and m.fps == pytest.approx(30.0, rel=1e-5)
    assert np.allclose(sk.offsets[sk.index("lhip")], [0.1, -0.05, 0.0])
    out = write_bvh(m, tmp_path / "out" / "tiny.bvh")
    text = out.read_text()
    assert "CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation" in text
    assert "CHANNELS 3 Xrotation Zrotation Yrotation" in text
    assert text.count("End Site") == 3
    m2 = read_bvh(out, scale=0.01)
    assert np.allclose(m2.channels, m.channels, atol=1e-8)
    assert np.array_equal(m2.skeleton.offsets, sk.offsets)


def test_crlf_and_lf_read_the_same(tmp_path):
    lf, crlf = tmp_path / "lf.bvh", tmp_path / "crlf.bvh"
    lf.write_bytes(TINY_BVH.encode())
    crlf.write_bytes(TINY_BVH.replace("\n", "\r\n").encode())
    a, b = read_bvh(lf), read_bvh(crlf)
    assert a.skeleton.names == b.skeleton.names
    assert np.array_equal(a.channels, b.channels)


def test_scale_detection_and_override(tmp_path, cmu_path):
    src = tmp_path / "tiny.bvh"
    src.write_text(TINY_BVH)  # a leg of about 95 units: centimetres
    assert read_bvh(src).scale == pytest.approx(0.01)
    assert read_bvh(src, scale=0.5).scale == 0.5
    m = read_bvh(cmu_path("35_01"))
    # CMU subject 35: leg (hip to toe) close to an adult's
    from torchtexture.analysis.phases import find_feet

    left = find_feet(m.skeleton)["left"]
    hip_to_tip = sum(np.linalg.norm(m.skeleton.offsets[j]) for j in m.skeleton.chain(left.tip)[3:])
    assert 0.7 < hip_to_tip < 1.1
    with pytest.raises(ValueError, match="scale"):
        read_bvh(src, scale=0.0)


def test_skip_first_frame(cmu_path):
    m = read_bvh(cmu_path("35_01"))
    m1 = read_bvh(cmu_path("35_01"), skip_first_frame=True)
    assert m1.num_frames == m.num_frames - 1
    assert np.array_equal(m1.channels, m.channels[1:])


# --------------------------------------------------------------------------- bad input
BAD_CASES = {
    # name: (edit of the tiny file, line number expected in the message, words expected)
    "truncated hierarchy": (lambda t: t.split("\tJOINT rhip")[0], None, "file ends early"),
    "motion inside hierarchy": (
        lambda t: t.replace("\tJOINT rhip", "MOTION\n\tJOINT rhip", 1), 26, "truncated"),
    "missing MOTION": (lambda t: t.split("MOTION")[0], None, "MOTION"),
    "MOTION misspelt": (lambda t: t.replace("MOTION", "MOTON"), 55, "MOTION"),
    "too few values": (lambda t: tiny_text(row1=" ".join(["0"] * 20)), 59, "expected 30"),
    "too many values": (lambda t: tiny_text(row1=" ".join(["0"] * 31)), 59, "expected 30"),
    "not a number": (lambda t: tiny_text(row1=" ".join(["0"] * 29 + ["1.2.3"])), 59,
                     "'1.2.3' is not a number"),
    "NaN": (lambda t: tiny_text(row1=" ".join(["0"] * 29 + ["nan"])), 59, "NaN"),
    "infinite": (lambda t: tiny_text(row1=" ".join(["inf"] + ["0"] * 29)), 59, "NaN or inf"),
    "frames count too big": (lambda t: t.replace("Frames: 3", "Frames: 4"), 56,
                             "'Frames: 4' but the file has 3"),
    "frames count too small": (lambda t: t.replace("Frames: 3", "Frames: 2"), 56,
                               "'Frames: 2' but the file has 3"),
    "zero frames": (lambda t: t.split("Frames: 3")[0] + "Frames: 0\nFrame Time: 0.0333333\n",
                    56, "zero frames"),
    "unknown channel": (lambda t: t.replace("Xrotation Zrotation Yrotation",
                                            "Xrotation Zrotation Wrotation", 1), 14,
                        "unknown channel 'Wrotation'"),
    "channel count": (lambda t: t.replace("CHANNELS 3 Xrotation Zrotation Yrotation",
                                          "CHANNELS 4 Xrotation Zrotation Yrotation", 1), 14,
                      "says 4 channels but lists 3"),
    "bad offset": (lambda t: t.replace("OFFSET 10 -5 0", "OFFSET 10 -5", 1), 9,
                   "OFFSET of 'lhip': expected 3 numbers"),
    "no frame time": (lambda t: t.replace("Frame Time: 0.0333333", "Frame Rate: 30"), 57,
                      "Frame Time"),
    "negative frame time": (lambda t: t.replace("Frame Time: 0.0333333", "Frame Time: -1"), 57,
                            "positive"),
    "not a BVH": (lambda t: "hello\n" + t, 1, "expected HIERARCHY"),
    "empty": (lambda t: "", None, "HIERARCHY"),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_input_names_file_and_line(case, tmp_path):
    edit, line, words = BAD_CASES[case]
    path = tmp_path / f"bad_{case.replace(' ', '_')}.bvh"
    path.write_text(edit(TINY_BVH))
    with pytest.raises(BVHError) as info:
        read_bvh(path, scale=0.01)
    err = info.value
    msg = str(err)
    assert path.name in msg and str(path) == err.path
    assert words in msg, msg
    if line is not None:
        assert err.line == line, msg
        assert f"line {line}:" in msg
    else:
        assert err.line == 0 if case == "empty" else f"line {err.line}:" in msg


def test_missing_file_is_bvh_error(tmp_path):
    with pytest.raises(BVHError, match="cannot read"):
        read_bvh(tmp_path / "nope.bvh")


def test_line_numbers_with_crlf(tmp_path):
    path = tmp_path / "bad_crlf.bvh"
    path.write_bytes(tiny_text(row1="0 0 x").replace("\n", "\r\n").encode())
    with pytest.raises(BVHError, match=r"line 59: frame 1: expected 30 numbers"):
        read_bvh(path)


# --------------------------------------------------------------------------- atomic write
def _listing(d):
    return sorted(p.name for p in d.iterdir())


def test_write_failure_leaves_nothing(tmp_path, monkeypatch):
    m = read_bvh(_tiny(tmp_path), scale=0.01)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    target = out_dir / "take.bvh"

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(bvh_mod.os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        write_bvh(m, target)
    assert _listing(out_dir) == []


def test_write_failure_keeps_existing_file(tmp_path, monkeypatch):
    m = read_bvh(_tiny(tmp_path), scale=0.01)
    target = tmp_path / "take.bvh"
    target.write_text("old")
    before = _listing(tmp_path)

    def bad_format(motion):
        raise RuntimeError("formatting failed")

    monkeypatch.setattr(bvh_mod, "format_bvh", bad_format)
    with pytest.raises(RuntimeError):
        write_bvh(m, target)
    assert target.read_text() == "old"
    assert _listing(tmp_path) == before


def test_written_file_has_ordinary_permissions(tmp_path):
    m = read_bvh(_tiny(tmp_path), scale=0.01)
    old = os.umask(0o022)
    try:
        out = write_bvh(m, tmp_path / "perm.bvh")
    finally:
        os.umask(old)
    assert out.stat().st_mode & 0o777 == 0o644
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


def test_write_onto_directory_fails_cleanly(tmp_path):
    m = read_bvh(_tiny(tmp_path), scale=0.01)
    target = tmp_path / "adir"
    target.mkdir()
    (target / "keep").write_text("x")
    before = _listing(tmp_path)
    with pytest.raises(OSError):
        write_bvh(m, target)
    assert _listing(tmp_path) == before
    assert _listing(target) == ["keep"]


def test_write_to_unwritable_dir(tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root can write anywhere")
    m = read_bvh(_tiny(tmp_path), scale=0.01)
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o500)
    try:
        with pytest.raises(OSError):
            write_bvh(m, d / "x.bvh")
        assert _listing(d) == []
    finally:
        d.chmod(0o700)


def _tiny(tmp_path):
    p = tmp_path / "tiny.bvh"
    p.write_text(TINY_BVH)
    return p
