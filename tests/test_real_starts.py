"""Real starts: ``model.init=fastdepth_nyu`` (a shipped name) and the encoder transfer ``model.init_encoder``."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from rtdepth.engine import Trainer, load_config
from rtdepth.engine.config import ConfigError
from rtdepth.models import create_model, load_model
from rtdepth.models.transfer import transfer_encoder
from test_engine_support import write_folder_dataset

BASE = ["loss.name=l1", "optim.lr=1e-4", "train.batch_size=2", "train.num_workers=0", "train.tensorboard=false",
        "sched.name=none", "train.epochs=1", "train.max_steps=1", "data.val_split=null", "data.size=64x64"]


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    return write_folder_dataset(tmp_path_factory.mktemp("data") / "tiny", n_train=2, n_val=1, size=(48, 64))


@pytest.mark.parametrize("name, focal", [("fastdepth_nyu", None), ("fastdepth_nyu_metric", 199.12)])
def test_model_init_takes_the_shipped_nyu_fastdepth_by_name(root, tmp_path, name, focal):
    cfg = load_config(None, [*BASE, f"model.init={name}", f"data.root={root}", f"out={tmp_path / 'ft'}"])
    trainer = Trainer(cfg, progress=False, verbose=False)
    shipped = load_model(name)
    assert trainer.cfg.model.name == "fastdepth_nyu" and trainer.model.depth_map == "linear"
    assert trainer.model.canonical_focal == (pytest.approx(focal) if focal else None)
    for (k, a), b in zip(trainer.model.state_dict().items(), shipped.state_dict().values()):
        assert torch.equal(a, b), k
    trainer.train()
    assert not torch.equal(trainer.model.decoder.head[0].weight, shipped.decoder.head[0].weight)  # it trained
    with pytest.raises(ValueError, match=r"holds a 'fastdepth_nyu' model, but model.name is 'fastdepth'"):
        Trainer(load_config(None, [*BASE, f"model.init={name}", "model.name=fastdepth", f"data.root={root}",
                                   f"out={tmp_path / 'x'}"]), progress=False)


def test_a_fastdepth_config_fine_tunes_the_nyu_network_once_it_names_it(root, tmp_path):
    """configs/fastdepth_synth.yaml names the unpruned ``fastdepth`` with a 0.1–10 m range: ``model.init`` keeps the
    source's architecture and output, so the config's name and range must give way, and the errors say how."""
    cfg_path = Path(__file__).resolve().parents[1] / "src" / "rtdepth" / "configs" / "fastdepth_synth.yaml"
    run = [f"data.root={root}", "data.synthetic=null", "train.num_workers=0", "train.max_steps=1",
           "data.val_split=null", "train.tensorboard=false", "train.batch_size=2", f"out={tmp_path / 'fd'}"]
    with pytest.raises(ValueError, match=r"model.name is 'fastdepth' \(.*set model.name=fastdepth_nyu"):
        Trainer(load_config(cfg_path, [*run, "model.init=fastdepth_nyu"]), progress=False)
    with pytest.raises(ValueError, match=r"outputs min_depth=0.001, the model to train min_depth=0.1; .*drop model.options.min_depth"):
        Trainer(load_config(cfg_path, [*run, "model.init=fastdepth_nyu", "model.name=fastdepth_nyu"]), progress=False)
    trainer = Trainer(load_config(cfg_path, [*run, "model.init=fastdepth_nyu", "model.name=fastdepth_nyu",
                                             "model.options={}"]), progress=False, verbose=False)
    assert trainer.model.max_depth == pytest.approx(18.283) and trainer.cfg.optim.name == "sgd"
    trainer.train()


def test_speed_050_takes_the_stem_and_block_1_depthwise_exactly():
    src = load_model("fastdepth_nyu").eval()
    dst = create_model("speed_050").eval()
    report = transfer_encoder(src, dst)
    assert [r["target"] for r in report.loaded] == ["encoder.stem.conv", "encoder.blocks.0.dw"]
    assert report.skipped[0] == {"source": "encoder.layers.1.pw", "target": "encoder.blocks.0.pw",
                                 "source_shape": [56, 16, 1, 1], "target_shape": [32, 16, 1, 1],
                                 "reason": "shapes differ"}
    assert report.parameters_loaded == 16 * 27 + 2 * 16 + 16 * 9 + 2 * 16
    torch.manual_seed(0)
    x = torch.rand(1, 3, 64, 64)
    with torch.no_grad():
        # SPEED pads its stride-2 stem bottom/right (TensorFlow), FastDepth symmetrically: SPEED's output (i, j)
        # sees input rows 2i..2i+2, FastDepth's 2i-1..2i+1, i.e. FastDepth's on the image shifted by one pixel.
        # Away from the border (zero padding differs once the normalisation is folded in) they are equal.
        y_dst = dst.encoder.stem(dst.normalize(x))
        y_src = src.encoder.layers[0](src.normalize(x[..., 1:, 1:]))
        torch.testing.assert_close(y_dst[..., 1:-1, 1:-1], y_src[..., 1:-1, 1:-1], rtol=1e-5, atol=1e-5)
        z = torch.rand(1, 16, 20, 20) * 6  # block 1's depthwise + its BatchNorm + ReLU6: equal everywhere
        a, b = dst.encoder.blocks[0], src.encoder.layers[1]
        torch.testing.assert_close(a.dw_act(a.dw_bn(a.dw(a.pad(z)))), b.dw_act(b.dw_bn(b.dw(b.pad(z)))),
                                   rtol=1e-5, atol=1e-5)


def test_the_transfer_stops_at_the_first_conv_that_does_not_fit_and_says_why():
    src = load_model("fastdepth_nyu")
    # SPEED at width 1: the stem is 32 wide (fastdepth_nyu's 16), so nothing corresponds, although block 6's
    # depthwise conv has fastdepth_nyu's shape (256×1×3×3): its input channels come from unloaded layers
    with pytest.raises(ValueError, match=r"no convolution .* fits speed \(encoder.layers.0.conv \[16, 3, 3, 3\] vs "
                                         r"encoder.stem.conv \[32, 3, 3, 3\]"):
        transfer_encoder(src, create_model("speed"))
    from rtdepth.models.fastdepth import NYU_DECODER_CHANNELS, NYU_ENCODER_CHANNELS

    widths = list(NYU_ENCODER_CHANNELS)
    widths[2] = 64  # layer 2 narrower: its pw and layer 3 differ; layer 4's depthwise (120) fits in shape only
    rep = transfer_encoder(src, create_model("fastdepth", encoder_channels=widths,
                                             decoder_channels=NYU_DECODER_CHANNELS))
    assert [r["source"] for r in rep.loaded] == ["encoder.layers.0.conv", "encoder.layers.1.dw",
                                                 "encoder.layers.1.pw", "encoder.layers.2.dw"]
    why = {r["source"]: r for r in rep.skipped}
    assert why["encoder.layers.2.pw"]["reason"] == "shapes differ"
    assert why["encoder.layers.4.dw"]["source_shape"] == why["encoder.layers.4.dw"]["target_shape"] == [120, 1, 3, 3]
    assert why["encoder.layers.4.dw"]["reason"] == "its input comes after encoder.layers.2.pw, which was not loaded"
    for name, shape in (("emtnet_s", r"\[12, 3, 3, 3\]"), ("monodepth", r"\[64, 3, 7, 7\]")):
        with pytest.raises(ValueError, match=rf"{name} has no MobileNet v1 encoder .* is {shape}"):
            transfer_encoder(src, create_model(name))
    with pytest.raises(ValueError, match="has no FastDepth MobileNet encoder"):
        transfer_encoder(create_model("speed_050"), create_model("speed_050"))


def test_an_unfolded_target_of_the_same_widths_reproduces_the_whole_encoder():
    """fastdepth_nyu's folded encoder into a FastDepth of its widths *with* BatchNorm: every layer loads and the
    encoder computes the same features (BatchNorm set to pass the folded bias on)."""
    from rtdepth.models.fastdepth import NYU_DECODER_CHANNELS, NYU_ENCODER_CHANNELS

    src = load_model("fastdepth_nyu").eval()
    dst = create_model("fastdepth", encoder_channels=NYU_ENCODER_CHANNELS, decoder_channels=NYU_DECODER_CHANNELS,
                       mean=(0.0, 0.0, 0.0), std=(1.0, 1.0, 1.0)).eval()
    report = transfer_encoder(src, dst)
    assert len(report.loaded) == 27 and not report.skipped
    x = torch.rand(1, 3, 64, 64)
    with torch.no_grad():
        (f_dst, s_dst), (f_src, s_src) = dst.encoder(dst.normalize(x)), src.encoder(src.normalize(x))
    torch.testing.assert_close(f_dst, f_src, rtol=1e-4, atol=1e-4)
    for k in s_src:
        torch.testing.assert_close(s_dst[k], s_src[k], rtol=1e-4, atol=1e-4)


def test_model_init_encoder_in_a_run(root, tmp_path):
    cfg = load_config(None, [*BASE, "model.name=speed_050", "model.init_encoder=fastdepth_nyu", f"data.root={root}",
                             f"out={tmp_path / 'enc'}"])
    trainer = Trainer(cfg, progress=False, verbose=False)
    fresh = create_model("speed_050")
    transfer_encoder(load_model("fastdepth_nyu"), fresh)  # deterministic: the same kernels as in the run
    torch.testing.assert_close(trainer.model.encoder.stem.conv.weight, fresh.encoder.stem.conv.weight)
    torch.testing.assert_close(trainer.model.encoder.blocks[0].dw.weight, fresh.encoder.blocks[0].dw.weight)
    summary = trainer.train()
    assert [r["target"] for r in summary["init_encoder"]["loaded"]] == ["encoder.stem.conv", "encoder.blocks.0.dw"]
    with pytest.raises(ConfigError, match="not both"):
        load_config(None, [*BASE, "model.init=fastdepth_nyu", "model.init_encoder=fastdepth_nyu"])
    with pytest.raises(ValueError, match="no convolution"):
        Trainer(load_config(None, [*BASE, "model.name=speed", "model.init_encoder=fastdepth_nyu",
                                   f"data.root={root}", f"out={tmp_path / 'x'}"]), progress=False)

