"""Foundation depth experts through ``transformers``: Depth Anything V2 (relative and metric heads), ZoeDepth
and DPT, behind the :class:`~rtdepth.models.base.DepthModel` interface.

Contract (as every rtdepth model): ``forward(image)`` takes raw RGB in [0, 1], ``[B,3,H,W]``, and returns
``[B,1,H,W]`` (``output_stride = 1``). The image processor's resizing and normalisation run **inside**
``forward``, in torch, so a batch of tensors goes through without PIL:

* Depth Anything V2 (``DPTImageProcessor`` as configured on the hub): keep the aspect ratio, scale "as
  little as possible" towards 518×518 (the factor closest to 1), round each side to a multiple of 14, bicubic
  (PIL-style antialiased, as the processor resizes 8-bit images, then clamped to [0, 1]), ImageNet mean/std.
  ``preprocess={"fit": "lower_bound", "antialias": False, "clamp": False}`` gives the DA-V2 reference code's
  ``infer_image`` instead: both sides ≥ 518 (scale = the larger factor, sides below 518 rounded up), OpenCV-style
  bicubic (a = −0.75) on the float image.
  The two agree whenever the larger scale factor is also the one closer to 1 (images of 518 px or more on both
  sides, VGA 480×640, KITTI 375×1242); they differ on small images, which the reference upsamples further.
* ZoeDepth (``ZoeDepthImageProcessor``): reflect-pad by ``int(√(H/2)·3)`` rows and ``int(√(W/2)·3)`` columns,
  keep the aspect ratio towards 384×512, multiple of 32 (the hub's ``ensure_multiple_of``; the class default
  1/32 is overridden by every published ``preprocessor_config.json``), bilinear with ``align_corners=True``,
  mean = std = 0.5. The output is resized to the padded size and the padding cropped, as in
  ``post_process_depth_estimation``. ZoeDepth-NK routes the whole batch through one head (the domain vote is
  summed over the batch, as in the reference).
* DPT (``DPTImageProcessor`` defaults): 384×384 without keeping the aspect ratio, bicubic (antialiased,
  clamped), mean = std = 0.5.

A local weights folder's ``preprocessor_config.json`` (size, resample, keep_aspect_ratio, ensure_multiple_of,
mean/std, do_pad) overrides these defaults; ``preprocess={...}`` overrides both. The prediction is resized back
to ``H×W`` bicubically (``align_corners=False``), as the processors' ``post_process_depth_estimation`` does.

Output kinds
------------
``output_kind = "metric"`` (Depth Anything V2 metric heads, ZoeDepth): metres, clamped to
``[min_depth, max_depth]`` (from the checkpoint: DA-V2 ``max_depth`` 20 indoor / 80 outdoor, ZoeDepth's bin
ranges). ``output_kind = "relative_inverse"`` (Depth Anything V2 relative, DPT/MiDaS): ``forward`` returns the
head's raw output — affine-invariant inverse depth, ≥ 0 — *not* ``DepthModel``'s sigmoid mapping, which would be
wrong for it; ``min_depth``/``max_depth`` are then only the placeholders ``DepthModel`` requires (no clamp).

Refinement plug-ins
-------------------
``refine=["seu"]``: metric experts apply :func:`~rtdepth.models.refine.seu` to the depth (then clamp). SEU's
foreground prior assumes *depth* (near = small). For ``relative_inverse`` outputs v (near = large) it is applied
through the order-reversing affine map d = −v, i.e.
``v̂ = −SEU(−v) = v + β·(max v − min v)·M ⊙ (1 − N(v))`` with ``M = 1[N(v) > τ]``: the same Eqs. 6–8 on a map whose depth order is the true one, without inverting an
affine-invariant map (1/v is not depth when the shift is unknown). ``refine=["simam"]`` inserts NoEffectSimAM on
the feature the DPT-style head reads (Depth Anything, DPT; RASE-Net's own setting) through a forward pre-hook;
ZoeDepth refuses it (its metric head reads every decoder level, there is no single pre-head feature).

Loading
-------
``create_model("depth_anything_v2_small")`` loads the official hub weights (needs internet or the Hugging Face
cache; without a reachable hub, or with ``HF_HUB_OFFLINE`` set, only the cache is read, decided within seconds:
:mod:`~rtdepth.models.experts.hub`); ``weights="path/to/folder"`` a local copy (``config.json``,
``model.safetensors`` or ``pytorch_model.bin``, ``preprocessor_config.json``); a missing folder or an uncached hub
id without network gives an error saying where to put them. ``weights=None`` builds the architecture with random
weights (latency and MACs do not depend on weight values): from ``hf_config`` (a transformers config dict; the
tests use tiny ones) or from the published architecture (parameter counts checked: DA-V2 S/B/L 24.8 M / 97.5 M /
335.3 M, DPT-Large 343.0 M, DPT-Hybrid 122.4 M, ZoeDepth-NK 345.1 M). After construction the expert resolves its
configuration (``resolved_config``): the full transformers config dict and the preprocessing are stored in
``model_config``, so ``save_pretrained`` / ``load_model`` rebuild it offline. ``transformers`` is an optional
extra (``pip install rtdepth[hf]``); it is imported only when an expert is built.

Modules: :mod:`~rtdepth.models.experts.preprocess` (the processors in torch),
:mod:`~rtdepth.models.experts.variants` (families, variants, reference architectures),
:mod:`~rtdepth.models.experts.loading` (folders, hub ids, the cache), :mod:`~rtdepth.models.experts.hub` (is the
hub reachable), :mod:`~rtdepth.models.experts.model` (``HFDepthExpert``, ``create_expert``). Every variant is one
row of ``VARIANTS``, registered in a loop.
"""

from __future__ import annotations

from ..registry import Variant, register_variants
from .loading import DEFAULT, require_transformers
from .model import HFDepthExpert, create_expert
from .preprocess import (Preprocess, postprocess_depth, preprocess_from_processor_config, preprocess_image,
                         processor_size, zoe_padding)
from .variants import FAMILIES, VARIANTS, ExpertFamily, ExpertVariant, reference_hf_config

# one entry point per published checkpoint; options: weights ("default" = the hub id, a local folder, another hub
# id, or None = random), hf_config (dict), preprocess (dict of Preprocess fields), refine, seu_tau, seu_beta,
# min_depth, max_depth
register_variants(create_expert, {name: Variant(f"{v.paper} (``{v.hub_id}``).", fixed={"name": name})
                                  for name, v in VARIANTS.items()}, tags=("expert",), module=__name__)

__all__ = ["DEFAULT", "FAMILIES", "VARIANTS", "ExpertFamily", "ExpertVariant", "HFDepthExpert", "Preprocess",
           "create_expert", "postprocess_depth", "preprocess_from_processor_config", "preprocess_image",
           "processor_size", "reference_hf_config", "require_transformers", "zoe_padding"]
