"""rtdepth.route.cache by value: the valid-pixel rule at its edges, the four statistics and the RMSE at any
scale by hand, subsets, the file round trip and its refusals, reuse-or-rebuild by key, and which frames of
which split a data source yields."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
import torch

from rtdepth.route.cache import (CACHE_VERSION, FrameCache, count_frames, frame_stats, iter_sources,
                                 load_or_build, valid_pixels)
from test_engine_support import write_folder_dataset


def test_valid_pixels_edges_and_missing_range():
    gt = torch.tensor([0.0, 5e-4, 1e-3, 0.5, 2.0, 10.0, 10.5, float("inf"), float("nan")])
    assert valid_pixels(gt, {"min_depth": 0.5, "max_depth": 10.0}).tolist() == [
        False, False, False, False, True, True, False, False, False]  # (min, max]: min excluded, max kept
    # no range, or None/0 in the meta: (1e-3, inf), finite
    expect = [False, False, False, True, True, True, True, False, False]
    for meta in ({}, {"min_depth": None, "max_depth": None}, {"min_depth": 0.0, "max_depth": 0}):
        assert valid_pixels(gt, meta).tolist() == expect, meta
    assert valid_pixels(gt, {"min_depth": 1e-6}).tolist() == expect  # the floor is 1e-3
    assert valid_pixels(gt, {"max_depth": 2.0}).tolist() == [False, False, False, True, True] + [False] * 4


def test_frame_stats_and_rmse_at_any_scale_by_hand():
    pred = torch.tensor([[1.0, 2.0], [3.0, 100.0]])
    gt = torch.tensor([[2.0, 2.0], [4.0, 0.0]])
    valid = gt > 0
    st = frame_stats(pred, gt, valid)
    assert st.dtype == torch.float64
    assert st.tolist() == [3.0, 1 + 4 + 9, 2 + 4 + 12, 4 + 4 + 16]  # n, ΣE², ΣEG, ΣG²
    cache = FrameCache(torch.zeros(1, 2), st[None, None], ["a"], ["d"], ["e"])
    for s in (0.5, 1.0, 1.3):
        e = s * pred[valid].double() - gt[valid].double()
        assert float(cache.rmse_at(s)) == pytest.approx(float(e.pow(2).mean().sqrt()), rel=1e-12)
    s_gt = 18 / 14  # ΣEG / ΣE²
    assert float(cache.gt_scale) == pytest.approx(s_gt, rel=1e-9)
    assert float(cache.rmse_scaled) == pytest.approx(float(cache.rmse_at(s_gt)), rel=1e-12)
    assert float(cache.rmse_raw) == pytest.approx(float(cache.rmse_at(1.0)))
    one = FrameCache(torch.zeros(1, 2), frame_stats(torch.tensor([3.0]), torch.tensor([2.0]),
                                                 torch.tensor([True]))[None, None], ["a"], ["d"], ["e"])
    assert float(one.rmse_raw) == pytest.approx(1.0) and float(one.rmse_at(0.5)) == pytest.approx(0.5)  # n = 1
    empty = FrameCache(torch.zeros(1, 2), torch.zeros(1, 1, 4, dtype=torch.float64), ["a"], ["d"], ["e"])
    assert float(empty.rmse_raw) == 0.0  # n = 0: no division by zero


def _cache(m: int = 4) -> FrameCache:
    torch.manual_seed(0)
    return FrameCache(torch.randn(m, 3), torch.rand(m, 2, 4, dtype=torch.float64), [f"f{i}" for i in range(m)],
                      ["in" if i % 2 else "out" for i in range(m)], ["a", "b"], {"size": [8, 8]}, [1.5, 2.5])


def test_subset_keeps_rows_in_order_and_everything_else():
    c = _cache()
    s = c.subset([3, 1])
    assert len(s) == 2 and s.names == ["f3", "f1"] and s.domains == ["in", "in"]
    assert torch.equal(s.emb, c.emb[[3, 1]]) and torch.equal(s.stats, c.stats[[3, 1]])
    assert (s.experts, s.key, s.costs) == (["a", "b"], {"size": [8, 8]}, [1.5, 2.5])
    assert s.experts is not c.experts and s.key is not c.key  # copies: editing one leaves the other
    assert c.subset(torch.tensor([0])).names == ["f0"]


def test_save_load_round_trip_and_refusals(tmp_path):
    c = _cache()
    c.save(tmp_path / "c.pt")
    d = FrameCache.load(tmp_path / "c.pt")
    assert torch.equal(d.emb, c.emb) and torch.equal(d.stats, c.stats)
    assert (d.names, d.domains, d.experts, d.key, d.costs) == (c.names, c.domains, c.experts, c.key, c.costs)
    for bad in ([1, 2], {"version": CACHE_VERSION + 1, "emb": c.emb}):
        torch.save(bad, tmp_path / "bad.pt")
        with pytest.raises(ValueError, match=rf"bad.pt: not a route cache of version {CACHE_VERSION}$"):
            FrameCache.load(tmp_path / "bad.pt")
    old = {k: v for k, v in torch.load(tmp_path / "c.pt", weights_only=False).items() if k != "costs"}
    torch.save(old, tmp_path / "old.pt")
    assert FrameCache.load(tmp_path / "old.pt").costs is None  # caches written before costs existed


def test_load_or_build_reuses_only_a_matching_key(tmp_path):
    path = tmp_path / "a" / "b" / "cache.pt"  # two new levels of folders
    built = []

    def build():
        c = _cache()
        c.key = {"v": len(built)}
        built.append(c)
        return c

    c, reused = load_or_build(path, {"v": 0}, build)
    assert not reused and path.is_file() and len(built) == 1
    c2, reused = load_or_build(path, {"v": 0}, build)
    assert reused and len(built) == 1 and c2.names == c.names
    _, reused = load_or_build(path, {"v": 1}, build)  # another key: rebuilt and saved over it
    assert not reused and len(built) == 2 and FrameCache.load(path).key == {"v": 1}
    path.write_bytes(b"not a torch file")
    _, reused = load_or_build(path, {"v": 1}, build)
    assert not reused and len(built) == 3


def test_iter_sources_split_every_limit_and_count(tmp_path):
    root = write_folder_dataset(tmp_path / "d", n_train=5, n_val=3)
    src = lambda split, every=1, limit=None, domain="x": SimpleNamespace(  # noqa: E731
        data=str(root), split=split, options={}, every=every, limit=limit, domain=domain)
    names = lambda srcs: [(d, s["meta"]["name"]) for d, s in iter_sources(srcs)]  # noqa: E731
    assert names([src("val")]) == [("x", "f005"), ("x", "f006"), ("x", "f007")]
    assert names([src("train", every=2)]) == [("x", "f000"), ("x", "f002"), ("x", "f004")]
    both = [src("train", every=2, limit=2, domain="a"), src("val", limit=1, domain="b")]
    assert names(both) == [("a", "f000"), ("a", "f002"), ("b", "f005")]
    assert count_frames(both) == 3 and count_frames([src("train", every=2)]) == 3
    assert count_frames([src("val")]) == 3 and count_frames([src("train", limit=9)]) == 5
    tagged = src("val", limit=1)
    tagged.options = {"transform": lambda smp: {**smp, "meta": {**smp["meta"], "name": "t-" + smp["meta"]["name"]}}}
    assert names([tagged]) == [("x", "t-f005")]  # the source's reader options reach the reader
    with pytest.raises(ValueError, match=r"data source .* \(split 'nope'\)"):
        list(iter_sources([src("nope")]))
