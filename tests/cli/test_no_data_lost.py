"""A failure half-way through writing leaves earlier files intact and no temporary files."""

from __future__ import annotations

import json

import pytest

from torchtexture._files import atomic_write
from torchtexture.cli import main


def _temps(folder):
    return [p for p in folder.rglob("*") if p.name.startswith(".") and p.suffix == ".tmp"]


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path):
    target = tmp_path / "a.txt"
    target.write_text("old")

    def half(tmp):
        tmp.write_text("new, half")
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError, match="No space"):
        atomic_write(target, half)
    assert target.read_text() == "old" and not _temps(tmp_path)


def test_sample_failing_mid_way_keeps_earlier_takes(cmu_path, tmp_path, monkeypatch, capsys):
    model = tmp_path / "style.pt"
    assert main(["fit", str(cmu_path("35_01")), "--bands", "3", "-o", str(model)]) == 0
    out = tmp_path / "walkers"
    assert main(["sample", str(model), "-n", "2", "--seconds", "1", "-o", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.glob("*.bvh")}
    import torchtexture.motion.bvh as bvh

    real, calls = bvh.format_bvh, []

    def failing(motion):
        calls.append(motion.name)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        return real(motion)

    monkeypatch.setattr(bvh, "format_bvh", failing)
    assert main(["sample", str(model), "-n", "2", "--seconds", "2", "-o", str(out)]) == 2
    assert "No space left" in capsys.readouterr().err
    first, second = sorted(before)
    assert {p.name for p in out.glob("*.bvh")} == set(before)
    assert (out / first).read_bytes() != before[first]  # rewritten whole (a 2-s take)
    assert (out / second).read_bytes() == before[second]  # the take not yet rewritten
    assert not _temps(out)


def test_check_out_failing_mid_way_keeps_the_earlier_report(cmu_path, tmp_path, monkeypatch,
                                                            capsys):
    out = tmp_path / "fs"
    assert main(["check", str(cmu_path("35_01")), "--out", str(out)]) == 0
    report = (out / "footskate.json").read_text()
    assert json.loads(report)
    import matplotlib.figure

    def broken(self, *a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", broken)
    assert main(["check", str(cmu_path("35_02")), "--out", str(out)]) == 2
    assert (out / "footskate.json").read_text() == report
    assert not _temps(out)
