"""rtdepth.losses: hand-computed values, float64 gradient checks, lower-resolution predictions, few/zero valid
pixels, the (partial) scale invariances, and input errors."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from rtdepth.losses import (LOSS_FUNCTIONS, LOSSES, SigLoss, berhu_loss, create_loss, l1_loss, si_loss, sig_loss,
                            sig_rms_loss, speed_loss)

L2 = math.log(2.0)


def t4(values, dtype=torch.float64) -> torch.Tensor:
    """A [1,1,H,W] tensor from a nested list."""
    return torch.tensor(values, dtype=dtype)[None, None]


def random_case(seed: int, b: int = 2, h: int = 6, w: int = 7, dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    target = torch.rand(b, 1, h, w, generator=g, dtype=dtype) * 5 + 0.5
    pred = target * (0.6 + 0.8 * torch.rand(b, 1, h, w, generator=g, dtype=dtype))
    mask = torch.rand(b, 1, h, w, generator=g) > 0.15
    return pred, target, mask


# --- values by hand ------------------------------------------------------------------------------------------
def test_sig_by_hand():
    pred, target = t4([[1.0, 4.0]]), t4([[1.0, 1.0]])
    # g = (0, ln 4): mean ln 2, population variance ln²2
    assert float(sig_loss(pred, target, eps=0.0)) == pytest.approx(L2 * math.sqrt(1.15))
    assert float(sig_loss(pred, target, eps=0.0, warm_up=True)) == pytest.approx(math.sqrt(0.15) * L2)
    g1 = math.log(4.001 / 1.001)  # the toolbox's eps = 1e-3 on both sides
    expected = math.sqrt((g1 / 2) ** 2 + 0.15 * (g1 / 2) ** 2)
    assert float(sig_loss(pred, target)) == pytest.approx(expected)
    assert float(sig_loss(pred, target, variance_focus=1.0, eps=0.0)) == pytest.approx(L2)


def test_sig_rms_is_eq1_by_hand():
    pred, target = t4([[1.0, 4.0, 2.0]]), t4([[1.0, 1.0, 1.0]])
    d = [0.0, 2 * L2, L2]
    expected = sum(x * x for x in d) / 3 - (sum(d) / 3) ** 2   # (1/T)Σd² − (1/T²)(Σd)²
    assert float(sig_rms_loss(pred, target)) == pytest.approx(expected)


def test_si_is_eq8_by_hand():
    pred, target = t4([[1.0, 4.0]]), t4([[1.0, 1.0]])
    g = [0.0, 2 * L2]
    expected = 10 * math.sqrt(sum(x * x for x in g) / 2 - 0.85 * (sum(g) / 2) ** 2)
    assert float(si_loss(pred, target)) == pytest.approx(expected)
    assert float(si_loss(pred, target, alpha=1.0, lam=0.0)) == pytest.approx(math.sqrt(2) * L2)


def test_si_equals_sig_without_eps_times_alpha():
    pred, target, mask = random_case(0)
    a = si_loss(pred, target, mask)
    b = 10 * sig_loss(pred, target, mask, eps=0.0)
    assert float(a) == pytest.approx(float(b), rel=1e-12)


def test_berhu_by_hand():
    pred, target = t4([[1.1, 2.5, 0.0]]), t4([[1.0, 2.0, 1.0]])
    mask = torch.ones_like(pred, dtype=torch.bool)
    # |e| = 0.1, 0.5, 1.0 ; c = 0.2 · 1.0 = 0.2 ; 0.1 ≤ c → 0.1 ; (0.25 + 0.04)/0.4 ; (1 + 0.04)/0.4
    expected = (0.1 + 0.29 / 0.4 + 1.04 / 0.4) / 3
    assert float(berhu_loss(pred, target, mask)) == pytest.approx(expected)
    # c is a constant: the gradient of the max-error pixel is e/(c·T) alone, with no term through c
    p = pred.clone().requires_grad_(True)
    berhu_loss(p, target, mask).backward()
    assert p.grad.flatten().tolist() == pytest.approx([0.1 / 0.1 / 3, 0.5 / 0.2 / 3, -1.0 / 0.2 / 3])
    # c continuous: at |e| = c both branches give c
    assert float(berhu_loss(t4([[1.2, 2.0]]), t4([[1.0, 1.0]]), threshold=0.2)) == pytest.approx((0.2 + 1.04 / 0.4) / 2)


def test_l1_by_hand_and_mask():
    pred, target = t4([[1.0, 3.0], [7.0, 0.0]]), t4([[2.0, 1.0], [0.0, 0.0]])
    assert float(l1_loss(pred, target)) == pytest.approx(1.5)   # default mask: target > 0
    mask = torch.tensor([[True, False], [False, False]])[None, None]
    assert float(l1_loss(pred, target, mask)) == pytest.approx(1.0)


def test_speed_by_hand():
    c = 0.25
    target = torch.ones(1, 1, 3, 3, dtype=torch.float64)
    pred = 1.0 + c * torch.arange(3, dtype=torch.float64).view(1, 1, 1, 3).expand(1, 1, 3, 3)
    # e = 0, c, 2c per column: l_depth = c. Interior pixel: raw Sobel ∂x p = (2c − 0)·(1 + 2 + 1) = 8c, ∂y = 0
    # l_grad = 8c; n_p = (−8c, 0, 1), n_t = (0, 0, 1): l_norm = 1 − 1/sqrt(1 + 64c²)
    expected = c + 8 * c + 1 - 1 / math.sqrt(1 + 64 * c * c)
    assert float(speed_loss(pred, target)) == pytest.approx(expected)


def test_speed_normal_term_by_hand():
    """Both maps sloped: the cosine must use n = (−∂x d, −∂y d, 1) for both (not a negated or swapped axis)."""
    a, b = 0.25, 0.1
    x = torch.arange(3, dtype=torch.float64)
    pred = (2.0 + a * x).view(1, 1, 1, 3).expand(1, 1, 3, 3).contiguous()
    target = (2.0 + b * x).view(1, 1, 1, 3).expand(1, 1, 3, 3).contiguous()
    cos = (64 * a * b + 1) / math.sqrt((1 + 64 * a * a) * (1 + 64 * b * b))
    depth = (0 + (a - b) + 2 * (a - b)) / 3
    assert float(speed_loss(pred, target)) == pytest.approx(depth + 8 * (a - b) + 1 - cos)
    target_y = target.transpose(2, 3).contiguous()  # the same slope along y: normals now orthogonal in x/y
    cos_y = 1 / math.sqrt((1 + 64 * a * a) * (1 + 64 * b * b))
    depth_y = float((pred - target_y).abs().mean())
    assert float(speed_loss(pred, target_y)) == pytest.approx(depth_y + 8 * a + 8 * b + 1 - cos_y)


def test_speed_gradient_terms_only_on_fully_valid_neighbourhoods():
    pred, target, _ = random_case(1, b=1, h=5, w=5)
    mask = torch.ones_like(target, dtype=torch.bool)
    mask[..., 0, 0] = False
    base = speed_loss(pred, target, mask)
    target2 = target.clone()
    target2[..., 0, 0] = 1e6
    assert float(speed_loss(pred, target2, mask)) == pytest.approx(float(base))
    # an all-valid 2-row image has no full 3x3 neighbourhood: only the depth term remains
    p2, t2 = pred[..., :2, :], target[..., :2, :]
    assert float(speed_loss(p2, t2)) == pytest.approx(float((p2 - t2).abs().mean()))


# --- every loss --------------------------------------------------------------------------------------------
ALL = sorted(LOSS_FUNCTIONS)


@pytest.mark.parametrize("name", ALL)
def test_invalid_target_pixels_change_nothing(name):
    pred, target, mask = random_case(2)
    fn = LOSS_FUNCTIONS[name]
    base = float(fn(pred, target, mask))
    target2 = torch.where(mask, target, torch.full_like(target, 123.0))
    pred2 = torch.where(mask, pred, torch.full_like(pred, 0.01)) if name != "speed" else pred
    assert float(fn(pred2, target2, mask)) == pytest.approx(base, rel=1e-12)


@pytest.mark.parametrize("name", ALL)
def test_module_equals_function(name):
    pred, target, mask = random_case(3)
    module = create_loss(name, loss_weight=2.5) if name != "sig" else create_loss("sig", warm_up=False,
                                                                                     loss_weight=2.5)
    assert isinstance(module, LOSSES[name])
    assert float(module(pred, target, mask)) == pytest.approx(2.5 * float(LOSS_FUNCTIONS[name](pred, target, mask)))


@pytest.mark.parametrize("name", ALL)
def test_gradcheck_float64(name):
    pred, target, mask = random_case(4, b=1, h=4, w=5)
    fn = LOSS_FUNCTIONS[name]
    if name == "berhu":
        # c = 0.2·max|e| is a constant of the loss: vary every pixel but the one holding the maximum error
        err = ((pred - target).abs() * mask).flatten()
        k = int(err.argmax())
        others = torch.ones(err.numel(), dtype=torch.bool)
        others[k] = False

        def f(x):
            full = pred.flatten().clone()
            full = full.masked_scatter(others, x)
            return fn(full.view_as(pred), target, mask)

        x0 = pred.flatten()[others].clone().requires_grad_(True)
        assert torch.autograd.gradcheck(f, (x0,), eps=1e-6, atol=1e-7)
    else:
        x0 = pred.clone().requires_grad_(True)
        assert torch.autograd.gradcheck(lambda x: fn(x, target, mask), (x0,), eps=1e-6, atol=1e-7)


@pytest.mark.parametrize("name", [n for n in ALL if n != "berhu"])  # berhu's constant c: see above
def test_gradcheck_through_upsampling(name):
    g = torch.Generator().manual_seed(5)
    target = torch.rand(1, 1, 6, 8, generator=g, dtype=torch.float64) * 3 + 1
    low = (torch.rand(1, 1, 3, 4, generator=g, dtype=torch.float64) * 3 + 1).requires_grad_(True)
    fn = LOSS_FUNCTIONS[name]
    assert torch.autograd.gradcheck(lambda x: fn(x, target, None), (low,), eps=1e-6, atol=1e-7)


@pytest.mark.parametrize("name", ALL)
def test_lower_resolution_prediction_is_upsampled(name):
    pred, target, mask = random_case(6, h=8, w=12)
    low = pred[..., ::2, ::2].contiguous()
    fn = LOSS_FUNCTIONS[name]
    up = F.interpolate(low, size=(8, 12), mode="bilinear", align_corners=False)
    assert float(fn(low, target, mask)) == pytest.approx(float(fn(up, target, mask)), rel=1e-12)
    with pytest.raises(ValueError, match="larger than target"):
        fn(pred, target[..., :4, :6], mask[..., :4, :6])


@pytest.mark.parametrize("name", ALL)
@pytest.mark.parametrize("n_valid", [0, 1, 2])
def test_few_or_no_valid_pixels(name, n_valid):
    target = torch.full((1, 1, 4, 4), 2.0, dtype=torch.float64)
    pred = target.clone().requires_grad_(True)   # pred == target: the worst case for square roots
    mask = torch.zeros(1, 1, 4, 4, dtype=torch.bool)
    mask.view(-1)[:n_valid] = True
    module = create_loss(name)
    module.train()
    loss = module(pred, target, mask)
    loss.backward()
    assert torch.isfinite(loss) and torch.isfinite(pred.grad).all()
    if n_valid == 0:
        assert float(loss.detach()) == 0.0 and float(pred.grad.abs().sum()) == 0.0
    pred2 = (target * 1.3).requires_grad_(True)
    loss2 = module(pred2, target, mask)
    loss2.backward()
    assert torch.isfinite(loss2) and torch.isfinite(pred2.grad).all()


# --- invariances -----------------------------------------------------------------------------------------------
def test_scale_invariances():
    pred, target, mask = random_case(7)
    s = 3.7
    # RMS Eq. 1 (variance of g) is exactly scale-invariant; so is si with λ = 1
    assert float(sig_rms_loss(s * pred, target, mask)) == pytest.approx(float(sig_rms_loss(pred, target, mask)))
    assert float(si_loss(s * pred, target, mask, lam=1.0)) == pytest.approx(float(si_loss(pred, target, mask,
                                                                                          lam=1.0)))
    # with variance focus λ = 0.85 only the variance term is: sig² − 0.15·mean(g)² is unchanged
    g = (torch.log(pred) - torch.log(target))[mask]

    def variance_part(p, shift):
        return float(sig_loss(p, target, mask, eps=0.0)) ** 2 - 0.15 * float(g.mean() + shift) ** 2

    assert variance_part(s * pred, math.log(s)) == pytest.approx(variance_part(pred, 0.0), rel=1e-9)
    assert float(si_loss(s * pred, target, mask)) != pytest.approx(float(si_loss(pred, target, mask)), rel=1e-3)
    # l1 and berhu are not scale-invariant but are equivariant: scaling pred and target scales the loss
    assert float(l1_loss(s * pred, s * target, mask)) == pytest.approx(s * float(l1_loss(pred, target, mask)))
    assert float(berhu_loss(s * pred, s * target, mask)) == pytest.approx(s * float(berhu_loss(pred, target, mask)))


def test_sig_warm_up_counter():
    pred, target, mask = random_case(8)
    loss = SigLoss(warm_iter=2)
    warm = float(sig_loss(pred, target, mask, warm_up=True))
    full = float(sig_loss(pred, target, mask))
    loss.eval()
    assert float(loss(pred, target, mask)) == pytest.approx(full)       # eval: no warm-up, no counting
    assert int(loss.warm_up_counter) == 0
    loss.train()
    got = [float(loss(pred, target, mask)) for _ in range(3)]
    assert got == pytest.approx([warm, warm, full])
    assert int(loss.state_dict()["warm_up_counter"]) == 2
    assert float(SigLoss(warm_up=False).train()(pred, target, mask)) == pytest.approx(full)


# --- errors ---------------------------------------------------------------------------------------------------
def test_input_errors_name_the_argument():
    pred, target, mask = random_case(9)
    with pytest.raises(ValueError, match=r"si: pred must be \[B,1,H,W\], got shape \(2, 6, 7\)"):
        si_loss(pred[:, 0], target, mask)
    with pytest.raises(ValueError, match=r"target must be \[B,1,H,W\]"):
        l1_loss(pred, target.expand(2, 2, 6, 7), mask)
    with pytest.raises(TypeError, match="valid_mask must be a bool tensor, got torch.float64"):
        l1_loss(pred, target, mask.double())
    with pytest.raises(ValueError, match=r"valid_mask shape \(2, 1, 3, 7\) differs from target shape"):
        l1_loss(pred, target, mask[..., :3, :])
    with pytest.raises(ValueError, match="pred batch 1 differs from target batch 2"):
        l1_loss(pred[:1], target, mask)
    with pytest.raises(ValueError, match="sig_rms: pred \\+ eps must be positive"):
        sig_rms_loss(pred - 10.0, target, mask)
    with pytest.raises(ValueError, match="unknown loss 'huber'; choose from"):
        create_loss("huber")
    with pytest.raises(TypeError, match="loss 'l1': bad options"):
        create_loss("l1", alpha=3)


def test_float32_training_step_decreases_loss():
    """One optimiser step on a free prediction lowers every loss (the gradients point the right way)."""
    torch.manual_seed(0)
    target = torch.rand(2, 1, 8, 8) * 4 + 1
    for name in ALL:
        logits = torch.zeros(2, 1, 4, 4, requires_grad=True)
        module = create_loss(name, **({"warm_up": False} if name == "sig" else {}))
        opt = torch.optim.SGD([logits], lr=0.05)
        with torch.no_grad():
            before = float(module(1.0 + 5.0 * torch.sigmoid(logits), target))
        for _ in range(5):
            opt.zero_grad()
            module(1.0 + 5.0 * torch.sigmoid(logits), target).backward()
            opt.step()
        with torch.no_grad():
            assert float(module(1.0 + 5.0 * torch.sigmoid(logits), target)) < before, name


def test_sobel_equals_conv2d_with_the_kernel():
    from rtdepth.losses import sobel

    x = torch.rand(2, 1, 7, 9, dtype=torch.float64)
    kx = torch.tensor([[-1.0, 0.0, 1.0], [-2.0, 0.0, 2.0], [-1.0, 0.0, 1.0]], dtype=torch.float64).view(1, 1, 3, 3)
    gx, gy = sobel(x)
    torch.testing.assert_close(gx, F.conv2d(x, kx))
    torch.testing.assert_close(gy, F.conv2d(x, kx.transpose(2, 3)))


# --- what mutation testing found unguarded (benchmarks/mutation.py) ---------------------------------------------
def _speed_by_loops(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> float:
    """SPEED's loss for one image, pixel by pixel with the Sobel kernels written out (an independent reading)."""
    p, t, m = pred[0, 0], torch.where(mask, target, torch.zeros_like(target))[0, 0], mask[0, 0]
    kx = [[-1, 0, 1], [-2, 0, 2], [-1, 0, 1]]
    total, n, depth = 0.0, 0, float((pred - target)[mask].abs().mean())
    for i in range(1, p.shape[0] - 1):
        for j in range(1, p.shape[1] - 1):
            if not bool(m[i - 1:i + 2, j - 1:j + 2].all()):
                continue
            def g(d, along_x, i=i, j=j):  # the kernel kx for ∂x, its transpose for ∂y, correlated at (i, j)
                return sum(kx[a][b] * float(d[i - 1 + (a if along_x else b), j - 1 + (b if along_x else a)])
                           for a in range(3) for b in range(3))

            pdx, pdy, tdx, tdy = g(p, True), g(p, False), g(t, True), g(t, False)
            grad = abs(pdx - tdx) + abs(pdy - tdy)
            cos = (pdx * tdx + pdy * tdy + 1) / math.sqrt((pdx ** 2 + pdy ** 2 + 1) * (tdx ** 2 + tdy ** 2 + 1))
            total += grad + 1 - cos
            n += 1
    return depth + (total / n if n else 0.0)


@pytest.mark.parametrize("seed", [0, 1])
def test_speed_against_a_pixel_by_pixel_reading(seed):
    pred, target, mask = random_case(seed, b=1, h=6, w=7)
    mask[..., 2, 3] = False  # several interior pixels drop out
    assert float(speed_loss(pred, target, mask)) == pytest.approx(_speed_by_loops(pred, target, mask), rel=1e-10)


@pytest.mark.parametrize("name", ALL)
def test_every_error_names_its_loss(name):
    fn = LOSS_FUNCTIONS[name]
    pred, target, mask = random_case(5)
    with pytest.raises(TypeError, match=rf"^{name}: pred must be a torch.Tensor, got list$"):
        fn([1.0], target, mask)
    with pytest.raises(TypeError, match=rf"^{name}: target must be a floating-point tensor, got torch.int64$"):
        fn(pred, target.long(), mask)
    with pytest.raises(ValueError, match=rf"^{name}: pred batch 2 differs from target batch 1$"):
        fn(pred, target[:1], mask[:1])
    with pytest.raises(ValueError, match=rf"^{name}: pred 6x8 \(HxW\) is larger than target 6x7"):
        fn(F.pad(pred, (0, 1)), target, mask)  # wider only
    with pytest.raises(TypeError, match=rf"^{name}: valid_mask must be a bool tensor, got list$"):
        fn(pred, target, [True])
    if name in ("sig", "sig_rms", "si"):
        with pytest.raises(ValueError, match=rf"^{name}: target \+ eps must be positive at valid pixels"):
            fn(pred, target - 100.0, mask)


def test_prepare_inputs_alone_says_loss():
    from rtdepth.losses import prepare_inputs

    with pytest.raises(TypeError, match=r"^loss: pred must be a torch.Tensor, got int$"):
        prepare_inputs(1, torch.ones(1, 1, 2, 2), None)


def test_log_losses_positivity_is_pred_plus_eps():
    pred, target, mask = random_case(6)
    tiny = torch.full_like(pred, 5e-4)  # below eps = 1e-3, but pred + eps > 0: allowed
    assert math.isfinite(float(sig_loss(tiny, target, mask, eps=1e-3)))
    with pytest.raises(ValueError, match="sig: pred \\+ eps must be positive"):
        sig_loss(torch.full_like(pred, -1e-3), target, mask, eps=1e-3)  # pred + eps = 0 exactly


def test_interior_valid_of_a_thin_mask_is_empty_with_the_right_shape():
    from rtdepth.losses import interior_valid

    for shape, out in (((2, 1, 2, 5), (2, 1, 0, 3)), ((1, 1, 6, 1), (1, 1, 4, 0)), ((3, 1, 1, 1), (3, 1, 0, 0))):
        got = interior_valid(torch.ones(shape, dtype=torch.bool))
        assert tuple(got.shape) == out and got.dtype == torch.bool


def test_modules_with_their_defaults_equal_the_functions():
    pred, target, mask = random_case(7)
    for name in ALL:
        module = create_loss(name, **({"warm_up": False} if name == "sig" else {})).eval()
        assert module.loss_weight == 1.0
        assert float(module(pred, target, mask)) == pytest.approx(float(LOSS_FUNCTIONS[name](pred, target, mask)))
    # options reach the functions
    assert float(create_loss("sig", warm_up=False, eps=0.5, variance_focus=0.3)(pred, target, mask)) == \
        pytest.approx(float(sig_loss(pred, target, mask, eps=0.5, variance_focus=0.3)))
    assert float(create_loss("sig_rms", eps=0.5)(pred, target, mask)) == \
        pytest.approx(float(sig_rms_loss(pred, target, mask, eps=0.5)))
    assert float(create_loss("si", alpha=3.0, lam=0.4, eps=0.5)(pred, target, mask)) == \
        pytest.approx(float(si_loss(pred, target, mask, alpha=3.0, lam=0.4, eps=0.5)))
    assert float(create_loss("berhu", threshold=0.5)(pred, target, mask)) == \
        pytest.approx(float(berhu_loss(pred, target, mask, threshold=0.5)))


def test_sig_warm_up_lasts_100_training_calls_by_default():
    pred, target, mask = random_case(8)
    loss = SigLoss().train()
    assert loss.warm_up_counter.dtype == torch.long and loss.warm_iter == 100
    warm = float(sig_loss(pred, target, mask, warm_up=True))
    full = float(sig_loss(pred, target, mask))
    got = [float(loss(pred, target, mask)) for _ in range(101)]
    assert got[:100] == pytest.approx([warm] * 100) and got[100] == pytest.approx(full)


def test_option_ranges_and_their_messages():
    for ok in (0.0, 1.0):
        SigLoss(variance_focus=ok)
        create_loss("si", lam=ok)
    SigLoss(warm_iter=0)
    for bad in (-0.1, 1.01):
        with pytest.raises(ValueError, match=rf"^variance_focus must lie in \[0, 1\], got {bad}$"):
            SigLoss(variance_focus=bad)
        with pytest.raises(ValueError, match=rf"^lam must lie in \[0, 1\], got {bad}$"):
            create_loss("si", lam=bad)
    with pytest.raises(ValueError, match=r"^warm_iter must be >= 0, got -1$"):
        SigLoss(warm_iter=-1)
    for bad in (0, -0.2):
        with pytest.raises(ValueError, match=rf"^threshold must be positive, got {bad}$"):
            create_loss("berhu", threshold=bad)


def test_interior_valid_stays_on_the_masks_device():
    """An empty interior is made on the mask's device ("meta" stands in for an accelerator here)."""
    from rtdepth.losses import interior_valid

    got = interior_valid(torch.ones(1, 1, 2, 5, dtype=torch.bool, device="meta"))
    assert got.device.type == "meta" and tuple(got.shape) == (1, 1, 0, 3)
