"""``torchtexture info``: the summary dict, its text, the command line and its errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from torchtexture import read_bvh
from torchtexture.analysis.info import band_ranges, default_bands, format_summary, summarize
from torchtexture.cli import main


@pytest.fixture(scope="module")
def summary_35(cmu_path):
    return summarize(read_bvh(cmu_path("35_01")), scale_detected=True)


def test_summary_of_normal_walk(summary_35):
    s = summary_35
    assert (s["joints"], s["end_sites"], s["channels"], s["frames"]) == (38, 7, 96, 359)
    assert s["fps"] == pytest.approx(120, rel=1e-4) and s["unit"] == "CMU units"
    assert s["reference_frame"] is True and s["analysed_frames"] == 358
    assert s["feet"]["left"]["ankle"] == "LeftFoot" and s["feet"]["right"]["toe"] == "RightToeBase"
    assert s["steps"] == {"left": 3, "right": 3}
    assert 0.6 < s["step_length_m"] < 0.8
    assert 95 < s["cadence_steps_per_min"] < 120
    assert 1.0 < s["root_speed_m_s"] < 1.6
    for name in ("right flat", "right toe", "left flat", "left toe"):
        assert s["phases"][name]["runs"] >= 2
    assert sum(p["share"] for p in s["phases"].values()) == pytest.approx(1.0)
    b = s["bands"]
    assert b["count"] == 6 and len(b["energy_deg2"]) == 6
    assert b["share"][0] > 0.7 and sum(b["share"]) == pytest.approx(1.0)
    assert sum(b["mean_share_per_dof"]) == pytest.approx(1.0)
    assert b["hz"][0] == [0.0, pytest.approx(1.875, rel=1e-4)]
    json.dumps(s)  # JSON-ready


def test_format_summary(summary_35):
    text = format_summary(summary_35)
    for words in ("35_01", "38 joints (7 End Sites)", "96 channels", "reference pose",
                  "CMU units", "detected from leg length", "LeftFoot", "left 3, right 3",
                  "steps/min", "right flat", "left toe", "band 5", "deg²"):
        assert words in text, words


def test_funky_walk_and_options(cmu_path):
    m = read_bvh(cmu_path("131_01"))
    s = summarize(m, bands=4)
    assert s["reference_frame"] is False and s["analysed_frames"] == m.num_frames
    assert s["feet"]["left"]["ankle"] == "LeftAnkle"
    assert s["steps"]["left"] >= 5 and s["steps"]["right"] >= 5
    assert s["bands"]["count"] == 4
    swapped = summarize(m, feet={"left": "RightAnkle", "right": "LeftAnkle"})
    assert swapped["steps"]["left"] == s["steps"]["right"]


def test_band_helpers():
    assert default_bands(120, 1000) == 6 and default_bands(30, 1000) == 4
    assert default_bands(120, 40) == 3  # short take: as many as it supports
    r = band_ranges(4, 30)
    assert r == [(0.0, 1.875), (1.875, 3.75), (3.75, 7.5), (7.5, 15.0)]


def test_no_contact_is_reported_not_raised(walk_35_01):
    ch = np.repeat(walk_35_01.channels[1:2], 120, axis=0)
    ch[:, 0] = np.arange(120) * 5.0 / walk_35_01.fps  # flies past at 5 m/s
    s = summarize(walk_35_01.with_channels(ch, name="flying"))
    assert "LeftFoot" in s["contacts_error"] and "feet=" in s["contacts_error"]
    assert "none:" in format_summary(s)


# -------------------------------------------------------------------------- command
def test_cli_info_text(cmu_path, capsys):
    assert main(["info", str(cmu_path("35_01"))]) == 0
    out = capsys.readouterr().out
    assert out.startswith("35_01") and "cadence" in out and "band 0" in out
    assert "still feet at y = +" in out


def test_summary_reports_the_floor_fit_lowers_a_take_by(summary_35, cmu_path):
    from torchtexture.analysis.floor import on_floor, standing_floor

    take = read_bvh(cmu_path("35_01")).drop_first_frame()
    fl = summary_35["standing_floor_m"]
    assert fl == pytest.approx(standing_floor(take), abs=1e-12)
    assert 0.004 < fl < 0.012  # CMU 35_01's still feet stand 6.8 mm up at 120 Hz
    assert f"still feet at y = +{1e3 * fl:.1f} mm" in format_summary(summary_35)
    # a take on its floor reads (nearly) 0, one lowered below it a negative height
    assert abs(summarize(on_floor(take, fl))["standing_floor_m"]) < 1e-3
    low = summarize(on_floor(take, fl + 0.003))
    assert low["standing_floor_m"] == pytest.approx(-0.003, abs=1e-3)
    assert "still feet at y = -3.0 mm" in format_summary(low)


def test_summary_without_a_floor_prints_none(summary_35, monkeypatch):
    """Where the floor cannot be found the JSON says None and the text leaves the line out."""
    import torchtexture.analysis.info as info
    from torchtexture.analysis.floor import FloorError

    def fails(*_a, **_k):
        raise FloorError("take 't' has 1 frame: finding its floor needs at least 2")

    monkeypatch.setattr(info, "standing_floor", fails)
    assert info._standing_floor(None, None) is None
    s = dict(summary_35, standing_floor_m=None)
    text = format_summary(s)
    assert "still feet" not in text and "cadence" in text


def test_cli_info_json_and_options(cmu_path, capsys):
    path = str(cmu_path("35_01"))
    assert main(["info", path, "--json", "--bands", "3", "--scale", "0.0564444444",
                 "--keep-first-frame", "--feet", "LeftFoot,RightFoot"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["bands"]["count"] == 3 and s["scale_detected"] is False
    assert s["analysed_frames"] == 359 and s["reference_frame"] is True


def test_cli_info_errors(tmp_path, capsys):
    bad = tmp_path / "broken.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n\tOFFSET 0 0\n")
    assert main(["info", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("torchtexture info: error:") and "broken.bvh, line 4" in err
    assert len(err.splitlines()) == 1
    assert main(["info", str(tmp_path / "missing.bvh")]) == 2
    assert "cannot read" in capsys.readouterr().err
    good = tmp_path / "x.bvh"
    good.write_text(read_bvh_text_of_tiny())
    assert main(["info", str(good), "--feet", "onlyone"]) == 2
    assert "--feet needs two joint names" in capsys.readouterr().err


def read_bvh_text_of_tiny() -> str:
    return ("HIERARCHY\nROOT r\n{\n\tOFFSET 0 0 0\n\tCHANNELS 3 Xposition Yposition Zposition\n"
            "\tEnd Site\n\t{\n\t\tOFFSET 0 1 0\n\t}\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n"
            "0 0 0\n")
