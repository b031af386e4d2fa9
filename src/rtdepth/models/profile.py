"""Model statistics: parameter counts and MACs (multiply-accumulates) at a given input size."""

from __future__ import annotations

import torch
from torch import nn

from .base import check_int_tuple


def count_parameters(module: nn.Module, trainable_only: bool = True) -> int:
    """Number of (trainable) parameters; buffers such as BatchNorm statistics are not counted."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad or not trainable_only)


@torch.no_grad()
def count_macs(model: nn.Module, input_size: tuple[int, int], batch: int = 1) -> int:
    """MACs of one forward pass at ``input_size = (H, W)``, counted from the ATen ops actually executed
    (convolutions, matmuls, attention) with ``torch.utils.flop_counter``; MACs = FLOPs / 2."""
    from torch.utils.flop_counter import FlopCounterMode, sdpa_flop_count

    input_size = check_int_tuple("count_macs", "input_size (H, W)", input_size, 2, 1)  # type: ignore[assignment]
    if int(batch) < 1:
        raise ValueError(f"count_macs: batch must be >= 1, got {batch}")

    def cpu_sdpa_flop(q_shape, k_shape, v_shape, *args, out_shape=None, **kwargs) -> int:
        # torch's table lacks the CPU flash kernel that F.scaled_dot_product_attention uses on CPU
        return sdpa_flop_count(q_shape, k_shape, v_shape)

    was_training = model.training
    model.eval()
    try:
        param = next(model.parameters(), None)
        x = torch.rand(batch, 3, *input_size, device=param.device if param is not None else "cpu")
        cpu_sdpa = getattr(torch.ops.aten, "_scaled_dot_product_flash_attention_for_cpu", None)
        mapping = {cpu_sdpa: cpu_sdpa_flop} if cpu_sdpa is not None else None
        counter = FlopCounterMode(display=False, custom_mapping=mapping)
        with counter:
            model(x)
        return int(counter.get_total_flops() // 2)
    finally:
        model.train(was_training)
