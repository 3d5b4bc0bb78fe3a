"""Contacts and phases: feet from names and topology, steps of a real walk, bad takes."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from torchtexture import ContactError, read_bvh
from torchtexture.analysis.phases import (
    BOTH_FLAT,
    FLIGHT,
    LEFT_FLAT,
    LEFT_TOE,
    PHASE_NAMES,
    RIGHT_FLAT,
    RIGHT_TOE,
    clean_runs,
    detect_contacts,
    find_feet,
    label_segments,
    merge_short_phases,
    phase_labels,
    step_statistics,
)


@pytest.fixture(scope="module")
def walk(cmu_path):
    return read_bvh(cmu_path("35_01"), skip_first_frame=True)


@pytest.fixture(scope="module")
def contacts(walk):
    return detect_contacts(walk)


def _renamed(m, mapping):
    sk = m.skeleton
    names = tuple(mapping(n, j) for j, n in enumerate(sk.names))
    return replace(m, skeleton=replace(sk, names=names))


def test_steps_alternate_on_normal_walk(contacts, walk):
    st = contacts.steps
    assert [s.foot for s in st] == ["right", "left"] * 3
    full = [s for s in st if s.start > 0 and s.end < walk.num_frames]
    assert len(full) >= 4
    for s in full:  # stance of a normal walk: 0.4 to 0.8 s
        assert 0.4 < s.frames / walk.fps < 0.8, s
    # consecutive footfalls overlap a little (double support), never by much
    for a, b in zip(st[:-1], st[1:], strict=True):
        assert -0.02 * walk.fps < a.end - b.start < 0.15 * walk.fps
    stats = step_statistics(contacts)
    assert 0.55 < stats["step_length_mean"] < 0.85
    assert 90 < stats["cadence"] < 130
    assert stats["step_time_std"] < 0.05
    # planted positions are on the floor and move forward along the walk
    pos = np.array([s.position for s in st])
    assert np.allclose(pos[:, 1], contacts.floor)
    root = walk.root_positions()
    heading = root[-1, [0, 2]] - root[0, [0, 2]]
    assert np.all(np.diff(pos[:, [0, 2]] @ heading) > 0)


def test_phases_follow_figure_1(contacts):
    segs = [lab for lab, s, e in label_segments(contacts.labels)]
    inner = segs[1:-1]
    cycle = [RIGHT_FLAT, RIGHT_TOE, LEFT_FLAT, LEFT_TOE]
    for a, b in zip(inner[:-1], inner[1:], strict=True):
        assert cycle[(cycle.index(a) + 1) % 4] == b
    durations = contacts.phase_durations()
    assert set(durations) == set(PHASE_NAMES)
    for name in ("right flat", "left flat"):
        assert all(0.35 < d < 0.6 for d in durations[name]), durations[name]
    for name in ("right toe", "left toe"):
        assert all(0.03 < d < 0.15 for d in durations[name]), durations[name]
    assert contacts.labels.shape == (len(contacts.heel["left"]),)


def test_frame_rate_independent(walk, contacts):
    c30 = detect_contacts(walk.resample(30))
    assert [s.foot for s in c30.steps] == [s.foot for s in contacts.steps]
    for a, b in zip(c30.steps, contacts.steps, strict=True):
        assert abs(a.start * 4 - b.start) <= 8 and abs(a.end * 4 - b.end) <= 8


def test_robust_to_mocap_noise(walk, contacts):
    rng = np.random.default_rng(0)
    ch = walk.channels.copy()
    pos = [i for i, c in enumerate(walk.skeleton.channels) if c.kind == "position"]
    ch[:, pos] += rng.normal(0, 0.001, (walk.num_frames, len(pos)))  # 1 mm jitter
    rot = [i for i, c in enumerate(walk.skeleton.channels) if c.kind == "rotation"]
    ch[:, rot] += rng.normal(0, 0.1, (walk.num_frames, len(rot)))  # 0.1 degree jitter
    noisy = detect_contacts(walk.with_channels(ch))
    assert [s.foot for s in noisy.steps] == [s.foot for s in contacts.steps]
    for a, b in zip(noisy.steps, contacts.steps, strict=True):
        assert abs(a.start - b.start) <= 6 and abs(a.end - b.end) <= 6


def test_funky_walk_has_steps_of_both_feet(cmu_path):
    m = read_bvh(cmu_path("131_01"))
    c = detect_contacts(m)
    feet = [s.foot for s in c.steps]
    assert feet.count("left") >= 5 and feet.count("right") >= 5
    assert c.labels.shape == (m.num_frames,)
    # the take ends standing still: both feet down, not in flight
    assert c.labels[-30:].tolist() == [BOTH_FLAT] * 30


# --------------------------------------------------------------------------- feet
def test_feet_from_both_cmu_namings(walk, cmu_path):
    f = find_feet(walk.skeleton)
    names = walk.skeleton.names
    assert (names[f["left"].ankle], names[f["left"].toe]) == ("LeftFoot", "LeftToeBase")
    assert (names[f["right"].ankle], names[f["right"].toe]) == ("RightFoot", "RightToeBase")
    assert walk.skeleton.is_end_site[f["left"].tip]
    other = read_bvh(cmu_path("131_01")).skeleton
    f = find_feet(other)
    assert (other.names[f["left"].ankle], other.names[f["left"].toe]) == ("LeftAnkle", "LeftToe")
    assert other.names[f["right"].ankle] == "RightAnkle"


@pytest.mark.parametrize("style", ["L{}", "{}_l", "{}.L", "l_{}", "Bip01 L {}"])
def test_feet_from_prefixes_and_suffixes(walk, style):
    def rename(n, j):
        for side, letter in (("Left", "L"), ("Right", "R")):
            if n.startswith(side):
                base = n[len(side):]
                s = style.replace("L", letter).replace("l", letter.lower())
                return s.format(base)
        return n

    m = _renamed(walk, rename)
    f = find_feet(m.skeleton)
    assert f["left"].ankle == walk.skeleton.index("LeftFoot")
    assert f["right"].ankle == walk.skeleton.index("RightFoot")


def test_feet_from_topology(walk, contacts):
    m = _renamed(walk, lambda n, j: f"j{j}")
    f = find_feet(m.skeleton)
    sk = walk.skeleton
    assert f["left"].ankle == sk.index("LeftFoot") and f["left"].toe == sk.index("LeftToeBase")
    assert f["right"].ankle == sk.index("RightFoot")
    c = detect_contacts(m)
    assert [s.foot for s in c.steps] == [s.foot for s in contacts.steps]


def test_feet_override(walk):
    f = find_feet(walk.skeleton, {"left": "LeftFoot", "right": ("RightFoot", "RightToeBase")})
    sk = walk.skeleton
    assert f["right"].toe == sk.index("RightToeBase")
    # swapping the names swaps the steps
    c = detect_contacts(walk, feet={"left": "RightFoot", "right": "LeftFoot"})
    assert [s.foot for s in c.steps] == ["left", "right"] * 3
    with pytest.raises(ContactError, match="both 'left' and 'right'"):
        find_feet(sk, {"left": "LeftFoot"})
    with pytest.raises(KeyError, match="no joint named 'Foot'"):
        find_feet(sk, {"left": "Foot", "right": "RightFoot"})


# ------------------------------------------------------------------------ bad takes
def test_no_contact_raises_clear_error(walk):
    """A take that flies past at 5 m/s never touches the floor."""
    ch = np.repeat(walk.channels[:1], 120, axis=0)
    x = next(i for i, c in enumerate(walk.skeleton.channels) if c.kind == "position")
    ch[:, x] = np.arange(120) * 5.0 / walk.fps
    m = walk.with_channels(ch, name="flying")
    with pytest.raises(ContactError) as info:
        detect_contacts(m)
    msg = str(info.value)
    for words in ("'flying'", "'LeftFoot'", "'LeftToeBase'", "'RightFoot'", "feet={'left'"):
        assert words in msg, msg


def test_no_feet_raises_clear_error(walk):
    from torchtexture import Skeleton

    sk = Skeleton(("a", "b"), (-1, 0), np.array([[0, 0, 0], [0, 1.0, 0]]),
                  (("Xposition", "Yposition", "Zposition"), ()), (False, True))
    with pytest.raises(ContactError, match="could not find the feet.*feet=\\{'left'"):
        find_feet(sk)


# ------------------------------------------------------------------------- pieces
def test_clean_runs():
    m = np.array([0, 1, 1, 0, 1, 1, 1, 0, 0, 0, 1, 0], dtype=bool)
    assert clean_runs(m, min_len=3, min_gap=2).astype(int).tolist() == \
        [0, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0]


def test_phase_labels_priorities():
    T = np.array
    heel = {"left": T([1, 0, 0, 0, 1], bool), "right": T([0, 0, 1, 0, 1], bool)}
    toe = {"left": T([1, 1, 0, 0, 0], bool), "right": T([0, 1, 1, 0, 0], bool)}
    lab = phase_labels(heel, toe)
    # frame 1: both feet on their toes after the left was flat -> the left foot's toe phase
    assert lab.tolist() == [LEFT_FLAT, LEFT_TOE, RIGHT_FLAT, FLIGHT, BOTH_FLAT]
    heel = {"left": T([0, 0], bool), "right": T([1, 0], bool)}
    toe = {"left": T([0, 1], bool), "right": T([1, 1], bool)}
    assert phase_labels(heel, toe).tolist() == [RIGHT_FLAT, RIGHT_TOE]
    assert label_segments(np.array([2, 2, 3])) == [(2, 0, 2), (3, 2, 3)]


def test_merge_short_phases():
    lab = np.array([LEFT_TOE] * 5 + [RIGHT_TOE] + [RIGHT_FLAT] * 5)
    assert merge_short_phases(lab, 3).tolist() == [LEFT_TOE] * 6 + [RIGHT_FLAT] * 5
    first = np.array([RIGHT_TOE] + [RIGHT_FLAT] * 5)
    assert merge_short_phases(first, 3).tolist() == [RIGHT_FLAT] * 6
    assert merge_short_phases(first, 0).tolist() == first.tolist()
