"""The torchtexture command: fit and sample end to end, and one-line errors for bad input."""

from __future__ import annotations

import pytest

from torchtexture import read_bvh
from torchtexture.cli import main


def test_fit_then_sample_writes_one_bvh_per_character(cmu_path, tmp_path, capsys):
    model = tmp_path / "style.pt"
    assert main(["fit", str(cmu_path("35_01")), "--bands", "3", "-o", str(model)]) == 0
    assert model.is_file() and "StyleModel(" in capsys.readouterr().out
    flat = tmp_path / "as_recorded.pt"
    assert main(["fit", str(cmu_path("35_01")), "--bands", "3", "--floor", "0", "--band-reach",
                 "none", "-o", str(flat)]) == 0
    from torchtexture import StyleModel

    assert StyleModel.load(model).floor == "auto" and StyleModel.load(flat).floor == 0.0
    assert StyleModel.load(model).band_reach == 1 and StyleModel.load(flat).band_reach is None
    out = tmp_path / "walkers"
    assert main(["sample", str(model), "-n", "2", "--seconds", "2", "--seed", "3",
                 "-o", str(out)]) == 0
    files = sorted(out.glob("*.bvh"))
    assert [f.name for f in files] == ["sample_3_000.bvh", "sample_3_001.bvh"]
    m = read_bvh(files[0])
    assert m.num_frames == 60 and abs(m.fps - 30) < 1e-3


@pytest.mark.parametrize("argv, expected", [
    (["fit", "missing.bvh", "-o", "x.pt"], "cannot read the file"),
    (["sample", "missing.pt", "-o", "out"], "no such style model file"),
    (["fit", "{take}", "--bands", "9", "-o", "x.pt"], "lower bands"),
    (["fit", "{take}", "--order", "7", "-o", "x.pt"], "max_dims"),
    (["fit", "{take}", "-o", "{tmp}"], "is a folder"),
    (["fit", "{take}", "--floor", "low", "-o", "x.pt"], "--floor must be 'auto' or a height"),
    (["fit", "{take}", "--floor", "nan", "-o", "x.pt"], "floor must be 'auto' or a height"),
    (["fit", "{take}", "--band-reach", "two", "-o", "x.pt"], "--band-reach must be a whole"),
    (["fit", "{take}", "--band-reach", "0", "-o", "x.pt"], "band_reach must be a whole"),
])
def test_errors_are_one_line(argv, expected, cmu_path, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = [a.format(take=cmu_path("35_01"), tmp=tmp_path) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert expected in err and len(err.splitlines()) == 1 and "Traceback" not in err


def test_sample_into_an_existing_file_is_an_error(cmu_path, tmp_path, capsys):
    model = tmp_path / "style.pt"
    main(["fit", str(cmu_path("35_01")), "--bands", "3", "-o", str(model)])
    blocker = tmp_path / "taken"
    blocker.write_text("a file, not a folder")
    assert main(["sample", str(model), "-n", "1", "--seconds", "1", "-o", str(blocker)]) == 2
    assert "taken" in capsys.readouterr().err


def test_check_compares_takes_at_one_frame_rate(cmu_path, tmp_path, capsys):
    import json

    out = tmp_path / "fs"
    assert main(["check", str(cmu_path("35_01")), "--fps", "30", "--no-plots",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "resampled from 120 to 30 fps" in text and "reference pose" in text
    row = json.loads((out / "footskate.json").read_text())["rows"][0]
    assert row["frames"] == 90 and abs(row["fps"] - 30) < 1e-6  # 358 frames at 120 Hz -> 90
