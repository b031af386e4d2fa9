"""The ``quick`` RMS preset's γ means something: at most 0.8 × the REL of the constant baseline (the training
set's median depth everywhere) on the preset's own validation split, rendered here as the search renders it."""

from __future__ import annotations

from rtdepth.data import load_dataset
from rtdepth.data.synthetic import render_dataset
from rtdepth.engine import evaluate
from rtdepth.engine.baseline import ConstantDepth
from rtdepth.engine.finetune import median_depth
from rtdepth.rms.config import load_search_config
from rtdepth.utils import parse_size


def test_quick_gamma_is_below_the_constant_baselines_rel(tmp_path):
    cfg = load_search_config(preset="quick")
    syn = cfg.data.synthetic
    root = tmp_path / "quick"
    render_dataset(root, scene=syn.scene, sequences=syn.sequences, frames=syn.frames, size=parse_size(syn.size),
                   seed=syn.seed, progress=False)
    median = median_depth(load_dataset("folder", root, split=cfg.data.train_split))
    val = load_dataset("folder", root, split=cfg.data.val_split)
    baseline_rel = evaluate(ConstantDepth(median), val, progress=False)["abs_rel"]
    assert 0.5 < baseline_rel < 1.5  # the streets of this set: far more than a REL of 0.1
    assert cfg.budgets.gamma <= 0.8 * baseline_rel + 1e-9, (cfg.budgets.gamma, baseline_rel)
