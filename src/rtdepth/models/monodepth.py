"""MonoDepth: the RMS paper's base model — a ResNet encoder with a monodepth2-style decoder.

The RMS paper (§3) uses MonoDepth as "a fundamental encoder–decoder structure: a ResNet encoder ... a decoder
of convolution and upsampling operations that fuses the encoder's features to restore resolution". We build
it as monodepth2 (Godard et al. 2019) does, supervised here:

* Encoder: :class:`~rtdepth.models.resnet.ResNetEncoder` (ResNet-18 by default, ResNet-50 for
  ``monodepth_r50``), five features at 1/2 … 1/32 with channels ``num_ch_enc``.
* Decoder, for i = 4, 3, 2, 1, 0 with ``num_ch_dec = (16, 32, 64, 128, 256)``:

      x = upconv_i_0(x)                       # ConvBlock: reflection pad 1 → 3×3 conv (bias) → ELU
      x = nearest_upsample_×2(x)
      x = concat(x, encoder feature i − 1)    # skip, for i > 0
      x = upconv_i_1(x)                       # ConvBlock

  ending at full resolution with 16 channels.
* Head: one reflection-padded 3×3 conv 16 → 1 at the finest scale (monodepth2 emits σ(disparity) at four
  scales; here the single head's raw output are the logits, which DepthModel maps with
  min + (max − min)·σ). ``output_stride = 1``.

Parameters: for ResNet-18, decoder + head 3,150,705 (monodepth2's 3,152,724 with four heads, less the
three coarse heads' 289 + 577 + 1,153), ``monodepth`` 14,327,217 in total (8.0 GMACs at 192×640); for
ResNet-50, decoder + head 9,012,081, ``monodepth_r50`` 32,520,113 (16.5 GMACs). Native input 192×640
(monodepth2's KITTI size), range 1e-3–80 m; inputs must have sides that are multiples of 32. ImageNet
weights from torchvision load with :func:`load_resnet_weights`.
"""

from __future__ import annotations

from typing import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from .base import DepthModel, check_int_tuple
from .registry import register_model
from .resnet import RESNET_LAYERS, ResNetEncoder, load_resnet_weights

__all__ = ["MonoDepth", "MonoDepthDecoder", "ConvBlock", "Conv3x3", "load_resnet_weights", "monodepth",
           "monodepth_r50"]

KITTI_SIZE = (192, 640)


class Conv3x3(nn.Sequential):
    """monodepth2's ``Conv3x3``: reflection pad 1, then a 3×3 conv with bias."""

    def __init__(self, cin: int, cout: int) -> None:
        super().__init__(nn.ReflectionPad2d(1), nn.Conv2d(cin, cout, 3))


class ConvBlock(nn.Sequential):
    """monodepth2's ``ConvBlock``: :class:`Conv3x3` followed by ELU."""

    def __init__(self, cin: int, cout: int) -> None:
        super().__init__(Conv3x3(cin, cout), nn.ELU(inplace=True))


class MonoDepthDecoder(nn.Module):
    """monodepth2's depth decoder without its heads: five features → ``num_ch_dec[0]`` channels at full size."""

    def __init__(self, num_ch_enc: Sequence[int], num_ch_dec: Sequence[int] = (16, 32, 64, 128, 256)) -> None:
        super().__init__()
        if len(num_ch_enc) != 5 or len(num_ch_dec) != 5:
            raise ValueError(f"MonoDepthDecoder: need 5 encoder and 5 decoder widths, got {list(num_ch_enc)} "
                             f"and {list(num_ch_dec)}")
        self.num_ch_enc, self.num_ch_dec = tuple(num_ch_enc), tuple(num_ch_dec)
        # upconv0[i] / upconv1[i] are monodepth2's ("upconv", i, 0) / ("upconv", i, 1)
        self.upconv0 = nn.ModuleList()
        self.upconv1 = nn.ModuleList()
        for i in range(5):
            cin = num_ch_enc[-1] if i == 4 else num_ch_dec[i + 1]
            self.upconv0.append(ConvBlock(cin, num_ch_dec[i]))
            skip = num_ch_enc[i - 1] if i > 0 else 0
            self.upconv1.append(ConvBlock(num_ch_dec[i] + skip, num_ch_dec[i]))

    def forward(self, features: Sequence[torch.Tensor]) -> torch.Tensor:
        x = features[-1]
        for i in range(4, -1, -1):
            x = F.interpolate(self.upconv0[i](x), scale_factor=2.0, mode="nearest")
            if i > 0:
                x = torch.cat([x, features[i - 1]], dim=1)
            x = self.upconv1[i](x)
        return x


class MonoDepth(DepthModel):
    """ResNet encoder + monodepth2 decoder + one full-resolution head (see the module docstring)."""

    input_multiple = 32  # the ResNet's five stride-2 stages, with skips

    def __init__(
        self,
        *,
        num_layers: int = 18,
        decoder_channels: Sequence[int] = (16, 32, 64, 128, 256),
        input_size: Sequence[int] = KITTI_SIZE,
        min_depth: float = 1e-3,
        max_depth: float = 80.0,
        refine: Sequence[str] = (),
    ) -> None:
        if num_layers not in RESNET_LAYERS:
            raise ValueError(f"MonoDepth: num_layers must be one of {sorted(RESNET_LAYERS)}, got {num_layers!r}")
        dec = check_int_tuple("MonoDepth", "decoder_channels", decoder_channels, 5)
        super().__init__(input_size=input_size, output_stride=1, min_depth=min_depth, max_depth=max_depth,
                         refine=refine)
        self.encoder = ResNetEncoder(num_layers)
        self.decoder = MonoDepthDecoder(self.encoder.num_ch_enc, dec)
        self.init_pre_head(dec[0])
        self.head = Conv3x3(dec[0], 1)

    def forward_logits(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.pre_head(self.decoder(self.encoder(x))))


@register_model
def monodepth(num_layers: int = 18, decoder_channels: Sequence[int] = (16, 32, 64, 128, 256),
              input_size: Sequence[int] = KITTI_SIZE, min_depth: float = 1e-3, max_depth: float = 80.0,
              refine: Sequence[str] = ()) -> MonoDepth:
    """MonoDepth with a ResNet-18 encoder (14.3 M parameters), KITTI 192×640, 1e-3–80 m, full-resolution."""
    return MonoDepth(num_layers=num_layers, decoder_channels=decoder_channels, input_size=input_size,
                     min_depth=min_depth, max_depth=max_depth, refine=refine)


@register_model
def monodepth_r50(num_layers: int = 50, decoder_channels: Sequence[int] = (16, 32, 64, 128, 256),
                  input_size: Sequence[int] = KITTI_SIZE, min_depth: float = 1e-3, max_depth: float = 80.0,
                  refine: Sequence[str] = ()) -> MonoDepth:
    """MonoDepth with a ResNet-50 encoder (32.5 M parameters), KITTI 192×640, 1e-3–80 m, full-resolution."""
    return MonoDepth(num_layers=num_layers, decoder_channels=decoder_channels, input_size=input_size,
                     min_depth=min_depth, max_depth=max_depth, refine=refine)
