"""StyleModel: fit on real CMU takes, deterministic batched sampling, save/load, bad input."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from torchtexture import Motion, StyleModel, StyleModelError, read_bvh
from torchtexture.analysis.floor import standing_floor
from torchtexture.analysis.phases import LEFT_FLAT, RIGHT_FLAT, find_feet, label_segments


@pytest.fixture(scope="module")
def model(walk_35_01):
    return StyleModel(bands=3, order=4).fit(walk_35_01)


def test_sample_shapes_and_units(model):
    takes = model.sample(3, seconds=4, seed=0)
    assert len(takes) == 3
    for m in takes:
        assert m.num_frames == 120 and m.fps == 30
        assert m.skeleton.same_layout(model.spec_.skeleton)
        root = m.root_positions()
        # a walk: the root stays at hip height and travels forward about 1 m/s or more
        assert 0.8 < root[:, 1].mean() < 1.1
        assert 2.0 < np.linalg.norm(root[-1, [0, 2]] - root[0, [0, 2]]) < 8.0


def test_same_seed_same_output_bit_for_bit(model):
    a = model.sample(2, frames=60, seed=7)
    b = model.sample(2, frames=60, seed=7)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.channels, y.channels)


def test_different_seeds_differ(model):
    a = model.sample(1, frames=60, seed=1)[0]
    b = model.sample(1, frames=60, seed=2)[0]
    assert np.abs(a.channels - b.channels).max() > 1.0
    two = model.sample(2, frames=60, seed=3)
    assert np.abs(two[0].channels - two[1].channels).max() > 1.0


def test_sampled_phases_follow_the_data(model):
    bands, phases = model.sample_tables(4, frames=150, seed=0)
    assert bands.shape == (4, 3, 150, model.spec_.num_dofs)
    pm = model.phase_model_
    seen = {(a, b) for i, a in enumerate(pm.labels) for j, b in enumerate(pm.labels)
            if pm.transitions[i, j] > 0}
    for row in phases.numpy():
        segs = label_segments(row)
        for (a, _, _), (b, _, _) in zip(segs[:-1], segs[1:], strict=True):
            assert (a, b) in seen


def test_samples_follow_their_phase_timeline(model):
    """The foot the timeline plants is the low one: motion and phases are coherent."""
    bands, phases = model.sample_tables(3, frames=240, seed=0)
    feet = find_feet(model.spec_.skeleton)
    for table, ph in zip(bands.sum(1).double(), phases.numpy(), strict=True):
        p = model.spec_.decode(table, model.fps).positions()
        left, right = p[:, feet["left"].toe, 1], p[:, feet["right"].toe, 1]
        assert left[ph == LEFT_FLAT].mean() + 0.02 < right[ph == LEFT_FLAT].mean()
        assert right[ph == RIGHT_FLAT].mean() + 0.02 < left[ph == RIGHT_FLAT].mean()


def test_save_load_round_trip(model, tmp_path):
    path = model.save(tmp_path / "style.pt")
    loaded = StyleModel.load(path)
    assert repr(loaded) == repr(model)
    a = model.sample(2, frames=40, seed=5)
    b = loaded.sample(2, frames=40, seed=5)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.channels, y.channels)


def test_fit_two_takes(cmu_path):
    takes = [read_bvh(cmu_path("35_01")), read_bvh(cmu_path("35_02"))]
    m = StyleModel(bands=3).fit(takes)
    assert m.take_names_ == ["35_01", "35_02"]
    assert "2 take(s)" in repr(m)


def test_repr_unfitted():
    assert "not fitted" in repr(StyleModel())
    with pytest.raises(StyleModelError, match="not fitted"):
        StyleModel().sample(1)


def test_different_skeletons_rejected(walk_35_01, walk_131_01):
    with pytest.raises(StyleModelError, match="different skeleton"):
        StyleModel().fit([walk_35_01, walk_131_01])


def test_short_take_rejected(walk_35_01):
    with pytest.raises(StyleModelError, match="at least"):
        StyleModel(order=4).fit(walk_35_01.slice(1, 20))


def test_too_many_bands_rejected(walk_35_01):
    with pytest.raises(StyleModelError, match="lower bands"):
        StyleModel(bands=8).fit(walk_35_01)


def test_order_beyond_max_dims_rejected(walk_35_01):
    with pytest.raises(StyleModelError, match="max_dims"):
        StyleModel(order=8).fit(walk_35_01)


def test_no_contacts_rejected(walk_35_01):
    ch = walk_35_01.channels.copy()
    x_col = [i for i, c in enumerate(walk_35_01.skeleton.channels)
             if c.joint == 0 and c.kind == "position" and c.axis == 0][0]
    ch[:, x_col] += 6.0 * np.arange(len(ch)) / walk_35_01.fps  # gliding at 6 m/s: no foot rests
    gliding = Motion(walk_35_01.skeleton, ch, walk_35_01.fps, walk_35_01.scale, "glide")
    with pytest.raises(StyleModelError, match="no foot contact"):
        StyleModel().fit(gliding)


def test_load_rejects_foreign_and_corrupt_files(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a model")
    with pytest.raises(StyleModelError, match="not a torchtexture style model"):
        StyleModel.load(bad)
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    with pytest.raises(StyleModelError, match="header"):
        StyleModel.load(foreign)
    with pytest.raises(StyleModelError, match="no such"):
        StyleModel.load(tmp_path / "missing.pt")


def test_damaged_model_file(model, tmp_path):
    path = model.save(tmp_path / "style.pt")
    from torchtexture.style.model import _unwrap, _wrap

    state = _unwrap(path, torch.load(path, weights_only=True))
    del state["spec"]
    torch.save(_wrap(state), path)  # a valid checksum over a state that lacks a part
    with pytest.raises(StyleModelError, match="damaged"):
        StyleModel.load(path)


def test_rare_phases_are_merged_and_merging_terminates():
    from torchtexture.style.model import merge_rare_phases

    a = np.array([0, 0, 1, 1] + [2] * 20 + [3] * 20)
    out = merge_rare_phases([a], 5)[0]
    assert set(out.tolist()) == {2, 3} and out[:24].tolist() == [2] * 24
    assert merge_rare_phases([np.array([0, 0, 1, 1])], 5)[0].tolist() == [0, 0, 0, 0]
    # counted over all takes: a phase rare in one take but common overall is kept
    b = np.array([1] * 10)
    assert 1 in merge_rare_phases([a, b], 5)[0]


def test_order_leaving_no_room_is_rejected(walk_35_01):
    with pytest.raises(StyleModelError, match="max_dims"):
        StyleModel(order=7).fit(walk_35_01)  # 1 + 7 + progress > 8
    m = StyleModel(order=6, bands=2).fit(walk_35_01)  # 1 + 6 + progress = 8: no parents
    assert m.levels_[0].parents.shape[1] == 1 and bool((m.levels_[-1].parents < 0).all())


def test_huge_requests_are_refused(model):
    with pytest.raises(StyleModelError, match="GiB"):
        model.sample(1000, seconds=1e6)


def test_save_into_a_folder_is_refused(model, tmp_path):
    with pytest.raises(StyleModelError, match="folder"):
        model.save(tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_a_character_does_not_depend_on_its_batch(model):
    """Character k of sample(n, seed) is the same walk for any n, and alone (first_index)."""
    one = model.sample(1, seconds=2, seed=3)[0].channels
    for n in (7, 100):
        takes = model.sample(n, seconds=2, seed=3)
        np.testing.assert_array_equal(takes[0].channels, one)
    alone = model.sample(1, seconds=2, seed=3, first_index=37)[0].channels
    np.testing.assert_array_equal(alone, takes[37].channels)
    assert not np.array_equal(takes[1].channels, one)


def test_diagonal_whitening_is_the_matrix_product_s_numbers(model, monkeypatch):
    """The paper's kernels whiten by a diagonal: the sampler multiplies by it instead of
    running the matrix product, and draws the same numbers to the bit."""
    from torchtexture.style import sampler

    assert all(sampler._diagonal_scale(lt.whiten_t) is not None for lt in model.tables_.levels)
    fast = model.sample_tables(3, seconds=2, seed=4)[0]
    monkeypatch.setattr(sampler, "_diagonal_scale", lambda w: None)  # the product
    assert torch.equal(model.sample_tables(3, seconds=2, seed=4)[0], fast)


def test_takes_are_put_on_their_floor_and_the_walks_stand_on_it(model, walk_35_01):
    """``floor="auto"`` lowers each take onto the floor its feet stand on (35_01: a few mm) and
    records by how much; the walks sampled are the ones of the take as recorded, standing that
    much lower; a number lowers every take by that height and 0.0 takes them as recorded."""
    as_recorded = StyleModel(floor=0.0).prepare(walk_35_01)  # 30 fps, T-pose dropped
    f = standing_floor(as_recorded)
    assert model.floors_ == [pytest.approx(f)] and 0.002 < f < 0.015
    assert standing_floor(model.prepare(walk_35_01)) == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_array_equal(
        as_recorded.channels, walk_35_01.without_reference_frame().resample(30.0).channels)
    assert standing_floor(StyleModel(floor=0.01).prepare(walk_35_01)) == pytest.approx(f - 0.01)
    # the same walks, standing f lower: a shift of the root's height shifts its kernels alike
    walks = model.sample(2, seconds=6, seed=3)
    recorded = StyleModel(bands=3, order=4, floor=0.0).fit(walk_35_01).sample(2, seconds=6,
                                                                              seed=3)
    y = [k for k, c in enumerate(walk_35_01.skeleton.channels)
         if c.joint == 0 and c.kind == "position" and c.axis == 1][0]
    for a, b in zip(walks, recorded, strict=True):
        d = b.channels - a.channels
        np.testing.assert_allclose(d[:, y], f, atol=1e-9)
        assert np.abs(np.delete(d, y, axis=1)).max() < 1e-9
    for bad in ("high", True, float("nan"), None):
        with pytest.raises(StyleModelError, match="floor must be"):
            StyleModel(floor=bad).fit(walk_35_01)
        with pytest.raises(StyleModelError, match="floor must be"):
            StyleModel(floor=bad).prepare(walk_35_01)
    lowered = StyleModel(floor=np.float32(0.01)).prepare(walk_35_01)
    assert standing_floor(lowered) == pytest.approx(f - 0.01, abs=1e-6)


def test_takes_of_one_style_each_get_their_own_floor(cmu_path):
    """Two takes of a session stand at different heights: each is lowered by its own."""
    takes = [read_bvh(cmu_path(t)) for t in ("35_01", "35_02")]
    m = StyleModel(bands=3).fit(takes)
    assert len(m.floors_) == 2 and abs(m.floors_[0] - m.floors_[1]) > 3e-4
    for t in takes:
        assert standing_floor(m.prepare(t)) == pytest.approx(0.0, abs=1e-9)


def test_files_from_before_the_floor_load_as_recorded(model, tmp_path):
    """A style model saved before ``floor`` existed was fitted on its takes as recorded, so it
    loads with ``floor=0.0``; a saved model keeps its floors."""
    from torchtexture.style import model as model_mod

    path = model.save(tmp_path / "style.pt")
    loaded = StyleModel.load(path)
    assert loaded.floor == "auto" and loaded.floors_ == model.floors_
    state = model_mod._unwrap(path, torch.load(path, weights_only=True))
    del state["params"]["floor"], state["floors"]
    state["version"] = 1
    old = tmp_path / "old.pt"
    torch.save(state, old)
    with pytest.warns(UserWarning, match="fit it again"):
        loaded = StyleModel.load(old)
    assert loaded.floor == 0.0 and loaded.floors_ == [0.0]


def test_files_from_before_band_reach_draw_as_they_did(model, tmp_path):
    """A style file saved before ``band_reach`` existed loads with ``band_reach=None`` and
    draws exactly what the same model without the filter draws; a new file keeps it."""
    from torchtexture.style import model as model_mod

    path = model.save(tmp_path / "style.pt")
    assert StyleModel.load(path).band_reach == 1
    state = model_mod._unwrap(path, torch.load(path, weights_only=True))
    del state["params"]["band_reach"]
    state["version"] = 3
    old = tmp_path / "old.pt"
    torch.save(model_mod._wrap(state), old)
    loaded = StyleModel.load(old)
    assert loaded.band_reach is None
    model.band_reach = None
    try:
        a, _ = model.sample_tables(1, frames=40, seed=3)
    finally:
        model.band_reach = 1
    b, _ = loaded.sample_tables(1, frames=40, seed=3)
    assert torch.equal(a, b)
    model.band_reach = 0
    try:
        with pytest.raises(StyleModelError, match="band_reach"):
            model.sample_tables(1, frames=40)
    finally:
        model.band_reach = 1
