"""Trial hashing (canonical JSON, sensitivity to every relevant input) and the trial cache."""

from __future__ import annotations

import json

import pytest

from rtdepth.rms import TrialStore, canonical_json, load_search_config, trial_hash
from rtdepth.rms.search import RMSSearch, data_identity
from rtdepth.rms.trials import folder_digest


def test_canonical_json_and_hash_ignore_key_order():
    a = {"kind": "train", "model": {"name": "speed", "options": {"width": 0.5, "max_depth": 80.0}}, "seed": 0}
    b = {"seed": 0, "model": {"options": {"max_depth": 80.0, "width": 0.5}, "name": "speed"}, "kind": "train"}
    assert canonical_json(a) == canonical_json(b) == (
        '{"kind":"train","model":{"name":"speed","options":{"max_depth":80.0,"width":0.5}},"seed":0}')
    assert trial_hash(a) == trial_hash(b) and len(trial_hash(a)) == 16
    assert trial_hash({**a, "seed": 1}) != trial_hash(a)
    assert trial_hash({**a, "model": {**a["model"], "options": {"width": 0.5, "max_depth": 40.0}}}) != trial_hash(a)


def test_hash_refuses_what_json_cannot_hold_exactly():
    with pytest.raises(ValueError, match="spec.x: nan"):
        trial_hash({"kind": "train", "x": float("nan")})
    with pytest.raises(TypeError, match="spec.y: set"):
        trial_hash({"kind": "train", "y": {1, 2}})
    with pytest.raises(ValueError, match="'kind' must be one of"):
        trial_hash({"kind": "nope"})


def test_store_round_trip_attempts_and_failures(tmp_path):
    store = TrialStore(tmp_path / "trials")
    spec = {"kind": "bench", "parent": "abc"}
    h = trial_hash(spec)
    assert store.load(h) is None and store.attempts(h) == 0
    store.begin(h, spec)
    store.fail(h, "boom")
    assert store.load(h) is None  # a failure is not a result: retried next time
    assert json.loads((store.dir(h) / "error.json").read_text())["error"] == "boom"
    store.begin(h, spec)
    rec = store.save(h, {"status": "ok", "latency_ms": 3.0})
    assert store.load(h) == rec == {"hash": h, "status": "ok", "latency_ms": 3.0}
    assert store.attempts(h) == 2 and not (store.dir(h) / "error.json").exists()
    assert json.loads((store.dir(h) / "spec.json").read_text()) == spec
    # a result file whose hash does not match its folder is not trusted
    (store.dir(h) / "result.json").write_text(json.dumps({"hash": "other", "status": "ok"}))
    assert store.load(h) is None


@pytest.fixture(scope="module")
def search(tmp_path_factory):
    out = tmp_path_factory.mktemp("rms_hash")
    s = RMSSearch(load_search_config(preset="micro"), out, progress=False)
    s.prepare_data()
    return s


def test_same_config_same_hash_in_another_folder(search, tmp_path):
    other = RMSSearch(load_search_config(preset="micro"), tmp_path / "elsewhere", progress=False)
    other.prepare_data()  # the synthetic data identity is its rendering block, not where it lies
    c, loss = search.cfg.candidates[0], search.step1_loss()
    assert other.train_trial(c, "ori", loss, "step1").hash == search.train_trial(c, "ori", loss, "step1").hash


def test_step2_ori_sig_cell_is_step1_trial_and_overrides_split_them(search, tmp_path):
    c, loss = search.cfg.candidates[0], search.step1_loss()
    s1 = search.train_trial(c, "ori", loss, "step1")
    assert search.train_trial(c, "ori", loss, "step2").hash == s1.hash  # Table 3's Ori./SigL cell is step 1's
    # a step-2 budget override changes step 2's hashes, not step 1's
    cfg = load_search_config(preset="micro", overrides=["training.step2={epochs: 2}"])
    other = RMSSearch(cfg, search.out, progress=False)
    other._data_ident = search._data_ident
    assert other.train_trial(c, "ori", loss, "step1").hash == s1.hash
    assert other.train_trial(c, "ori", loss, "step2").hash != s1.hash
    assert other.train_trial(c, "ori", loss, "step2").spec["training"]["epochs"] == 2


@pytest.mark.parametrize("override", [
    "seed=1", "training.epochs=2", "training.batch_size=1", "training.optim.lr=0.01", "data.size=64x32",
    "data.synthetic.seed=1", "data.augment_options={rotate_degrees: 5.0}", "eval.protocol=kitti_eigen",
    "candidates=[{name: speed_050, options: {input_size: [64, 64], min_depth: 0.5, max_depth: 40.0}}]",
    "losses=[{name: sig, label: SigL, options: {warm_iter: 2}}]",
])
def test_every_relevant_change_changes_the_step1_hash(search, tmp_path, override):
    cfg = load_search_config(preset="micro", overrides=[override])
    other = RMSSearch(cfg, tmp_path / "o", progress=False)
    if override.startswith("data.synthetic"):
        other.prepare_data()  # renders the other dataset: its identity is its own rendering block
    else:
        other._data_ident = data_identity(cfg, search.data_root)
    base = search.train_trial(search.cfg.candidates[0], "ori", search.step1_loss(), "step1")
    new = other.train_trial(other.cfg.candidates[0], "ori", other.step1_loss(), "step1")
    assert new.hash != base.hash


def test_labels_and_executor_do_not_change_hashes(search, tmp_path):
    cfg = load_search_config(preset="micro", overrides=[
        "candidates=[{name: speed_050, label: tiny, options: {input_size: [64, 64], min_depth: 0.5, max_depth: 80.0}}]",
        "executor.kind=process", "budgets.gamma=0.1", "name=renamed"])
    other = RMSSearch(cfg, tmp_path / "o", progress=False)
    other._data_ident = search._data_ident
    a = search.train_trial(search.cfg.candidates[0], "ori", search.step1_loss(), "step1")
    b = other.train_trial(other.cfg.candidates[0], "ori", other.step1_loss(), "step1")
    assert a.hash == b.hash and b.label == "tiny"


def test_recipe_loss_parent_scheme_and_target_enter_the_hash(search):
    c, loss = search.cfg.candidates[0], search.step1_loss()
    base = search.train_trial(c, "ori+flip", loss, "step2")
    assert search.train_trial(c, "ori+mask", loss, "step2").hash != base.hash
    assert search.train_trial(c, "ori+flip", loss, "step2", parent="0123456789abcdef").hash != base.hash
    from rtdepth.rms.config import LossSpec

    assert search.train_trial(c, "ori+flip", LossSpec(name="berhu"), "step2").hash != base.hash
    q = search.compress_trial("aaaa", "fp16", None)
    assert search.compress_trial("bbbb", "fp16", None).hash != q.hash  # another parent's weights
    assert search.compress_trial("aaaa", "fp32", None).hash != q.hash
    b = search.bench_trial("aaaa", "x")
    assert b.spec["machine"]["cpu_count"] >= 1
    other = RMSSearch(load_search_config(preset="micro", overrides=["target.threads=2"]), search.out, progress=False)
    assert other.bench_trial("aaaa", "x").hash != b.hash


def test_pretrained_weights_are_hashed_by_content(search, tmp_path):
    from rtdepth.models import create_model

    m = create_model("speed_050", input_size=(64, 64))
    m.save_pretrained(tmp_path / "w")
    d1 = folder_digest(tmp_path / "w")
    assert folder_digest(tmp_path / "w") == d1
    with open(tmp_path / "w" / "model.safetensors", "r+b") as fh:  # flip one byte of the weights
        fh.seek(-1, 2)
        last = fh.read(1)
        fh.seek(-1, 2)
        fh.write(bytes([last[0] ^ 1]))
    assert folder_digest(tmp_path / "w") != d1


def test_prepare_completes_an_interrupted_rendering_and_refuses_other_data(search, tmp_path):
    from rtdepth.rms.search import SearchError

    s = RMSSearch(load_search_config(preset="micro"), tmp_path / "o", progress=False)
    s.prepare_data()
    assert s._data_ident == search._data_ident  # rendering is deterministic: same content digest
    victim = sorted((s.data_root / "meta").iterdir())[-1]  # a frame whose rendering "was killed"
    victim.unlink()
    (s.data_root / "rgb" / (victim.stem + ".png")).unlink()
    s.prepare_data()
    assert s._data_ident == search._data_ident
    other = RMSSearch(load_search_config(preset="micro", overrides=[
        f"data.root={s.data_root}", "data.synthetic.seed=3"]), tmp_path / "p", progress=False)
    with pytest.raises(SearchError, match="data.root: .* holds a different synthetic dataset .*seed=0"):
        other.prepare_data()
