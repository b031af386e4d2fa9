"""A depth network's output checked by value (the depth maps' range alone cannot fail: the logit map bounds it).

``check_depth_output(model, x, shape)``: the output has ``shape``; it is the model's logits through the
log-sigmoid map computed here by hand, ``d = exp(log d_min + (log d_max − log d_min)·σ(z))``; each image's depth
is that image's alone (the batch run equals the one-image runs: no batch statistics leak at eval); and two
different images get different depth maps with spatial structure (no constant or input-blind output).
"""

from __future__ import annotations

import math

import torch


def check_depth_output(model, x: torch.Tensor, shape: tuple[int, ...]) -> torch.Tensor:
    with torch.no_grad():
        y = model(x)
        z = model.forward_logits(model.normalize(x))
        singles = torch.cat([model(x[i:i + 1]) for i in range(len(x))])
    assert tuple(y.shape) == shape, y.shape
    assert model.depth_map == "log_sigmoid"
    lo, hi = math.log(model.min_depth), math.log(model.max_depth)
    torch.testing.assert_close(y, torch.exp(lo + (hi - lo) / (1 + torch.exp(-z))), rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(y, singles, rtol=1e-4, atol=1e-5)
    assert (y[0] - y[1]).abs().max() > 1e-4  # two random images: two depth maps
    assert (y.flatten(1).std(1) > 1e-4).all()  # not one value over the image
    return y
