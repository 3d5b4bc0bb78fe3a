"""Damaged style model files end in ``StyleModelError`` — truncated, bit-flipped, another
format version, a pickle that would run code — and a failed save keeps the earlier file."""

from __future__ import annotations

import os
import pickle
import random

import pytest
import torch

from torchtexture import StyleModel, StyleModelError
from torchtexture.style import model as model_mod


@pytest.fixture(scope="module")
def saved(walk_35_01, tmp_path_factory):
    path = tmp_path_factory.mktemp("model") / "style.pt"
    StyleModel().fit([walk_35_01]).save(path)
    return path.read_bytes()


def _load_bytes(tmp_path, data: bytes) -> None:
    path = tmp_path / "damaged.pt"
    path.write_bytes(data)
    with pytest.raises(StyleModelError, match=str(path)):
        StyleModel.load(path)


def test_truncated(saved, tmp_path):
    rng = random.Random(0)
    for cut in [0, 1, 10, 100, len(saved) // 2, len(saved) - 1] + rng.sample(range(len(saved)),
                                                                            20):
        _load_bytes(tmp_path, saved[:cut])


def test_bit_flipped(saved, tmp_path):
    """Any flipped bit — in the zip structure, the pickle or the tensor data — is found."""
    rng = random.Random(1)
    for _ in range(40):
        b = bytearray(saved)
        i = rng.randrange(len(b))
        b[i] ^= 1 << rng.randrange(8)
        _load_bytes(tmp_path, bytes(b))


def test_wrong_format_version(saved, tmp_path):
    path = tmp_path / "v99.pt"
    state = torch.load(_write(tmp_path, saved), weights_only=True)
    state["version"] = 99
    torch.save(state, path)
    with pytest.raises(StyleModelError, match="format version 99 is not supported"):
        StyleModel.load(path)


def test_version_1_files_still_load(saved, tmp_path):
    state = model_mod._unwrap(tmp_path, torch.load(_write(tmp_path, saved), weights_only=True))
    state["version"] = 1
    path = tmp_path / "v1.pt"
    torch.save(state, path)
    assert StyleModel.load(path).sample(1, frames=10)[0].num_frames == 10


class _RunsCode:
    def __reduce__(self):
        return (os.system, (f"touch {_RunsCode.marker}",))


@pytest.mark.parametrize("how", ["torch.save", "pickle", "inside the payload"])
def test_pickle_that_runs_code_is_refused_unrun(tmp_path, saved, how):
    marker = tmp_path / "pwned"
    _RunsCode.marker = marker
    path = tmp_path / "evil.pt"
    evil = {"format": model_mod.FORMAT, "version": 1, "params": _RunsCode()}
    if how == "torch.save":
        torch.save(evil, path)
    elif how == "pickle":
        path.write_bytes(pickle.dumps(evil))
    else:  # a well-formed outer file with a valid checksum over an evil payload
        state = model_mod._unwrap(path, torch.load(_write(tmp_path, saved), weights_only=True))
        state["params"] = _RunsCode()
        torch.save(model_mod._wrap(state), path)
    with pytest.raises(StyleModelError):
        StyleModel.load(path)
    assert not marker.exists()


def _write(tmp_path, data: bytes):
    path = tmp_path / "good.pt"
    path.write_bytes(data)
    return path


# --------------------------------------------------------------------- no data lost
def _listing(d):
    return sorted(p.name for p in d.iterdir())


@pytest.mark.parametrize("failure", ["exception mid-write", "disk full", "read-only folder"])
def test_failed_save_keeps_the_earlier_file(walk_35_01, tmp_path, monkeypatch, failure, saved):
    model = StyleModel.load(_write(tmp_path, saved))
    (tmp_path / "good.pt").unlink()
    target = tmp_path / "style.pt"
    target.write_bytes(b"earlier model")
    before = _listing(tmp_path)
    real_save = torch.save

    def half_then_fail(obj, f, *a, **k):
        real_save(obj, f, *a, **k)
        if not isinstance(f, (str, os.PathLike)):  # the in-memory payload
            return
        with open(f, "r+b") as fh:  # half the bytes written, then the failure
            fh.truncate(os.path.getsize(f) // 2)
        if failure == "disk full":
            raise OSError(28, "No space left on device")
        raise RuntimeError("injected failure mid-write")

    if failure == "read-only folder":
        if os.geteuid() == 0:
            import torchtexture._files as files_mod  # where style models are written from

            monkeypatch.setattr(files_mod.tempfile, "mkstemp", _refuse)
        else:
            tmp_path.chmod(0o500)
    else:
        monkeypatch.setattr(model_mod.torch, "save", half_then_fail)
    try:
        with pytest.raises((OSError, RuntimeError)):
            model.save(target)
    finally:
        tmp_path.chmod(0o700)
    assert target.read_bytes() == b"earlier model"
    assert _listing(tmp_path) == before


def _refuse(*a, **k):
    raise PermissionError(13, "Permission denied")
