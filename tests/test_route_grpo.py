"""GRPO's equations (MAV-SLAM §4.3, Eqs. 1–8) on hand-made numbers, and GRPO learning a toy routing problem."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import torch

from rtdepth.route import grpo
from rtdepth.route.cache import FrameCache, frame_stats
from rtdepth.route.config import GRPOConfig
from rtdepth.route.policy import PolicyNet
from rtdepth.route.train import greedy_metrics, train_policy


def test_eq1_rmse_by_hand_and_mask():
    pred = torch.tensor([[1.0, 2.0, 3.0, 9.0]])
    gt = torch.tensor([[1.0, 4.0, 0.0, 5.0]])  # gt 0 = invalid: errors 0, 2, 4 over three pixels
    assert float(grpo.rmse(pred, gt)) == pytest.approx(math.sqrt((0 + 4 + 16) / 3))
    valid = torch.tensor([[True, True, False, False]])
    assert float(grpo.rmse(pred, gt, valid)) == pytest.approx(math.sqrt(2.0))


def test_eq2_scale_is_the_least_squares_closed_form():
    g = torch.Generator().manual_seed(0)
    E = torch.rand(3, 50, generator=g) + 0.1
    G = torch.rand(3, 50, generator=g) * 4
    s = grpo.lstsq_scale(E, G)
    for b in range(3):  # the minimiser of ||s·E − G||² from numpy's least squares
        ref = np.linalg.lstsq(E[b].numpy()[:, None].astype(np.float64), G[b].numpy().astype(np.float64), rcond=None)[0]
        assert float(s[b]) == pytest.approx(float(ref[0]), rel=1e-5)
        assert float(s[b]) == pytest.approx(float((E[b] * G[b]).sum() / ((E[b] ** 2).sum() + 1e-8)), rel=1e-6)
    # hand numbers: E = (1, 2), G = (2, 5): (2 + 10) / (1 + 4) = 2.4; an exact multiple recovers its factor
    assert float(grpo.lstsq_scale(torch.tensor([[1.0, 2.0]]), torch.tensor([[2.0, 5.0]]))) == pytest.approx(2.4)
    assert float(grpo.lstsq_scale(E[:1], 3.5 * E[:1])) == pytest.approx(3.5, rel=1e-6)
    # the cache's sufficient statistics give the same scale and RMSE
    st = frame_stats(E[0], G[0], torch.ones(50, dtype=torch.bool))
    c = FrameCache(torch.zeros(1, 1), st.view(1, 1, 4), ["f"], ["d"], ["e"])
    assert float(c.gt_scale[0, 0]) == pytest.approx(float(s[0]), rel=1e-6)
    assert float(c.rmse_scaled[0, 0]) == pytest.approx(float(grpo.rmse(s[0] * E[:1], G[:1])), rel=1e-5)


def test_rank_rewards_paper_table_ties_and_extension_to_n_experts():
    r = grpo.rank_rewards(torch.tensor([[0.3, 0.1, 0.2], [0.5, 0.5, 0.1], [float("nan"), 1.0, 2.0]]))
    assert torch.allclose(r, torch.tensor([[0.2, 1.0, 0.5], [0.5, 0.5, 1.0], [0.2, 1.0, 0.5]]))
    assert grpo.rank_reward_table(2).tolist() == pytest.approx([1.0, 0.5])
    assert grpo.rank_reward_table(5).tolist() == pytest.approx([1.0, 0.5, 0.2, 0.08, 0.032])
    with pytest.raises(ValueError, match="strictly decreasing"):
        grpo.rank_reward_table(3, (1.0, 1.0, 0.2))


def test_eq3_normalisation_by_hand():
    # mean 5, population std 2
    r = grpo.normalize_rewards(torch.tensor([2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]))
    assert r.tolist() == pytest.approx([-1.5, -0.5, -0.5, -0.5, 0.0, 0.0, 1.0, 2.0], abs=1e-6)
    # the paper's three rewards: mean 17/30, std sqrt(0.98/9)
    r = grpo.normalize_rewards(torch.tensor([1.0, 0.5, 0.2]))
    mu, sd = 1.7 / 3, math.sqrt(((1 - 1.7 / 3) ** 2 + (0.5 - 1.7 / 3) ** 2 + (0.2 - 1.7 / 3) ** 2) / 3)
    assert r.tolist() == pytest.approx([(1 - mu) / sd, (0.5 - mu) / sd, (0.2 - mu) / sd], rel=1e-5)
    assert grpo.normalize_rewards(torch.ones(4)).tolist() == [0.0] * 4  # ε keeps equal rewards finite
    assert torch.equal(grpo.grpo_advantage(torch.tensor([1.0, 0.0])), grpo.normalize_rewards(torch.tensor([1.0, 0.0])))


def test_eq4_ratio_by_hand():
    r = grpo.probability_ratio(torch.log(torch.tensor([0.6, 0.25])), torch.log(torch.tensor([0.5, 0.5])))
    assert r.tolist() == pytest.approx([1.2, 0.5])


def test_eq6_clipped_policy_loss_by_hand_and_its_gradient():
    ratio = torch.tensor([1.5, 0.5, 1.1, 0.7], requires_grad=True)
    adv = torch.tensor([1.0, -1.0, -2.0, 2.0])
    # per element −min(rA, clip(r)A): −min(1.5, 1.2) = −1.2; −min(−0.5, −0.8) = 0.8; −(−2.2) = 2.2; −min(1.4, 1.6) = −1.4
    loss = grpo.policy_loss(ratio, adv, 0.2)
    assert float(loss.detach()) == pytest.approx((-1.2 + 0.8 + 2.2 - 1.4) / 4)
    loss.backward()
    # clipped elements (1 and 2) pass no gradient; the others −A/4
    assert ratio.grad.tolist() == pytest.approx([0.0, 0.0, 0.5, -0.5])


def test_eq7_min_of_two_by_hand_and_gradient_path():
    s_cur = torch.tensor([1.0, 2.0, 3.0])
    s_new = torch.tensor([1.5, 3.0, 3.0], requires_grad=True)
    gt = torch.tensor([2.0, 2.0, 1.0])
    loss = grpo.scale_loss(s_cur, s_new, gt)
    assert loss.tolist() == pytest.approx([0.25, 0.0, 4.0])
    loss.sum().backward()
    # s_new closer → its gradient 2(s_new − gt); farther → none; tie → s_new's
    assert s_new.grad.tolist() == pytest.approx([-1.0, 0.0, 4.0])


def test_eq8_total_loss_by_hand():
    assert float(grpo.total_loss(torch.tensor(0.5), torch.tensor([0.3, 0.6, 0.0]))) == pytest.approx(0.8)
    assert float(grpo.total_loss(torch.tensor(-0.1), torch.tensor([0.2, 0.4]))) == pytest.approx(0.2)
    with pytest.raises(ValueError, match="per-expert"):
        grpo.total_loss(torch.tensor(0.5), torch.tensor(0.3))


def _toy_cache(M: int = 160, D: int = 12, seed: int = 0) -> tuple[FrameCache, torch.Tensor]:
    """Two domains; expert 0 is exact on domain 0, expert 1 exact up to a factor 2 on domain 1; on the other
    domain each predicts a wrong map (the ground truth mirrored)."""
    g = torch.Generator().manual_seed(seed)
    dom = torch.arange(M) % 2
    centers = torch.randn(2, D, generator=g)
    emb = centers[dom] + 0.8 * torch.randn(M, D, generator=g)
    gt = 1 + 5 * torch.rand(M, 64, generator=g)
    wrong = gt.flip(1) * 0.7 + 1
    e0 = torch.where(dom[:, None] == 0, gt, wrong)
    e1 = torch.where(dom[:, None] == 1, gt / 2, wrong)
    valid = torch.ones(64, dtype=torch.bool)
    stats = torch.stack([torch.stack([frame_stats(e0[i], gt[i], valid), frame_stats(e1[i], gt[i], valid)])
                         for i in range(M)])
    return FrameCache(emb, stats, [str(i) for i in range(M)], [f"d{d}" for d in dom.tolist()], ["a", "b"]), dom


@pytest.mark.parametrize("candidate", ["perturbed", "rollout"])
def test_grpo_routes_each_domain_to_its_exact_expert_and_learns_the_scale(candidate):
    cache, dom = _toy_cache()
    torch.manual_seed(0)
    policy = PolicyNet(cache.emb.shape[1], 2, (32,))
    policy.set_normalization(cache.emb)
    cfg = GRPOConfig(epochs=12, batch_size=32, lr=3e-3, scale_candidate=candidate)
    before = greedy_metrics(policy, cache, cfg)["agree"]
    train_policy(policy, cache, cfg, seed=0)
    with torch.no_grad():
        logits, scales = policy(cache.emb)
    a = logits.argmax(1)
    for d in (0, 1):
        assert float((a[dom == d] == d).float().mean()) >= 0.95
    assert before <= 0.6  # π starts uniform: argmax picks expert 0 everywhere
    # expert 1 predicts half the depth on its domain: its scale head learns ≈ 2 (the Eq. 2 scale)
    s = float(scales[dom == 1, 1].median())
    if candidate == "perturbed":
        assert s == pytest.approx(2.0, rel=0.1)
    else:  # the rollout reading gates updates that overshoot: slower, but on its way from 1 to 2
        assert 1.5 < s < 2.2


def test_grpo_resume_continues_exactly():
    cache, _ = _toy_cache(M=64)
    cfg = GRPOConfig(epochs=4, batch_size=16)
    torch.manual_seed(1)
    straight = PolicyNet(cache.emb.shape[1], 2, (16,))
    start = {k: v.clone() for k, v in straight.state_dict().items()}
    full = train_policy(straight, cache, cfg, seed=3)
    states = []
    resumed = PolicyNet(cache.emb.shape[1], 2, (16,))
    resumed.load_state_dict(start)
    train_policy(resumed, cache, cfg.model_copy(update={"epochs": 2}), seed=3,
                 on_epoch=lambda row, st: states.append(st))
    again = PolicyNet(cache.emb.shape[1], 2, (16,))
    out = train_policy(again, cache, cfg, seed=3, state=states[-1])
    for k, v in straight.state_dict().items():
        assert torch.allclose(v, again.state_dict()[k]), k
    assert [r["reward"] for r in out["log"]] == [r["reward"] for r in full["log"]]


def test_cost_aware_ranking_by_hand():
    from rtdepth.route.train import frame_rewards

    # one frame, two experts: RMSE 1.0 (slow, 100 ms) and 1.2 (fast, 25 ms); n = 1, G = 0 so RMSE = sqrt(ΣE²)
    stats = torch.tensor([[[1.0, 1.0, 0.0, 0.0], [1.0, 1.44, 0.0, 0.0]]], dtype=torch.float64)
    c = FrameCache(torch.zeros(1, 2), stats, ["f"], ["d"], ["slow", "fast"], costs=[100.0, 25.0])
    assert frame_rewards(c, GRPOConfig(rank_by="raw")).tolist() == [[1.0, 0.5]]
    # λ = 1: 1.0·(1 + 1) = 2.0 against 1.2·(1 + 0.25) = 1.5 → the fast expert ranks first
    assert frame_rewards(c, GRPOConfig(rank_by="raw", cost_weight=1.0)).tolist() == [[0.5, 1.0]]
    c.costs = None
    with pytest.raises(ValueError, match="expert times"):
        frame_rewards(c, GRPOConfig(rank_by="raw", cost_weight=1.0))


# --- per image, options and refusals, by value (what mutation testing found unguarded) -------------------------
def test_rmse_and_scale_per_image_with_masks_and_eps():
    pred = torch.tensor([[1.0, 2.0, 3.0], [2.0, 2.0, 2.0]])
    gt = torch.tensor([[2.0, 2.0, 0.0], [1.0, 3.0, 5.0]])
    assert grpo.rmse(pred, gt).tolist() == pytest.approx([math.sqrt(0.5), math.sqrt(11 / 3)])
    valid = torch.tensor([[True, False, False], [False, False, True]])
    assert grpo.rmse(pred, gt, valid).tolist() == pytest.approx([1.0, 3.0])
    assert grpo.lstsq_scale(pred, gt, valid).tolist() == pytest.approx([2 / (1 + 1e-8), 10 / (4 + 1e-8)])
    assert grpo.lstsq_scale(pred, gt, valid, eps=1.0).tolist() == pytest.approx([1.0, 2.0])
    assert math.isnan(float(grpo.rmse(pred[:1], gt[:1], torch.zeros(1, 3, dtype=torch.bool))))
    img = torch.rand(2, 1, 4, 5, dtype=torch.float64) + 0.5  # any [B, ...] is one row per image
    assert grpo.rmse(img, 2 * img).tolist() == pytest.approx(img.flatten(1).pow(2).mean(1).sqrt().tolist())
    assert grpo.rmse(img, 2 * img).dtype == torch.float64


def test_reward_table_edges():
    assert grpo.rank_reward_table(3, (1.0,)).tolist() == pytest.approx([1.0, 0.5, 0.25])  # one entry: halve
    assert grpo.rank_reward_table(3, (1.0, 0.6)).tolist() == pytest.approx([1.0, 0.6, 0.36])
    assert grpo.rank_reward_table(1).tolist() == [1.0] and grpo.rank_reward_table(3).dtype == torch.float32
    with pytest.raises(ValueError, match=r"^num_experts must be >= 1, got 0$"):
        grpo.rank_reward_table(0)
    for bad in ((), (1.0, 0.0), (1.0, -0.5), (0.5, 1.0)):
        with pytest.raises(ValueError, match=rf"^rank rewards must be positive and strictly decreasing, got "
                                             rf"{re.escape(str(list(bad)))}$"):
            grpo.rank_reward_table(3, bad)
    r = grpo.rank_rewards(torch.tensor([[0.2, 0.1]]), table=(2.0, 1.0))
    assert r.tolist() == [[1.0, 2.0]]


def test_refusals_name_their_arguments():
    a, b = torch.zeros(1, 2), torch.zeros(1, 3)
    with pytest.raises(TypeError, match=r"^pred and gt must be tensors, got list and Tensor$"):
        grpo.rmse([0.0], a)
    with pytest.raises(ValueError, match=r"^pred and gt must have the same shape, got \(1, 2\) and \(1, 3\)$"):
        grpo.lstsq_scale(a, b)
    with pytest.raises(ValueError, match=r"^pred must be \[B, \.\.\.\] \(one row per image\), got shape \(2,\)$"):
        grpo.rmse(torch.zeros(2), torch.zeros(2))
    with pytest.raises(ValueError, match=r"^valid must have the shape of gt \(1, 2\), got \(1, 3\)$"):
        grpo.rmse(a, a, torch.ones(1, 3, dtype=torch.bool))
    for bad in (torch.zeros(3), [[0.1]]):
        with pytest.raises(ValueError, match=r"^errors must be a \[B, N\] tensor, got (\(3,\)|list)$"):
            grpo.rank_rewards(bad)
    for bad in (torch.zeros(0), [1.0]):
        with pytest.raises(ValueError, match=r"^rewards must be a non-empty tensor$"):
            grpo.normalize_rewards(bad)
    with pytest.raises(ValueError, match=r"^logp_new and logp_old must have the same shape"):
        grpo.probability_ratio(a, b)
    with pytest.raises(ValueError, match=r"^ratio and advantage must have the same shape"):
        grpo.policy_loss(a, b)
    for bad in (1.0, -0.1):
        with pytest.raises(ValueError, match=rf"^clip_eps must lie in \[0, 1\), got {bad}$"):
            grpo.policy_loss(a, a, bad)
    with pytest.raises(ValueError, match=r"^s_current and s_new must have the same shape"):
        grpo.scale_loss(a, b, b)
    with pytest.raises(ValueError, match=r"^s_new and s_gt must have the same shape"):
        grpo.scale_loss(a, a, b)
    with pytest.raises(ValueError, match=r"^l_scale must be a non-empty \[N\] tensor of per-expert scale losses$"):
        grpo.total_loss(torch.tensor(0.5), torch.zeros(0))
    with pytest.raises(ValueError, match=r"^l_policy must be a scalar tensor$"):
        grpo.total_loss(torch.tensor([0.5, 0.1]), torch.ones(2))
    assert float(grpo.total_loss(torch.tensor([0.5]), torch.ones(2))) == 1.5  # a one-element policy loss is fine


def test_clip_and_eps_options_by_value():
    ratio, adv = torch.tensor([1.5, 0.5]), torch.tensor([1.0, -1.0])
    assert float(grpo.policy_loss(ratio, adv)) == pytest.approx((-1.2 + 0.8) / 2)  # ε = 0.2 by default
    assert float(grpo.policy_loss(ratio, adv, 0.0)) == pytest.approx((-1.0 + 1.0) / 2)  # no room: r = 1
    assert float(grpo.policy_loss(ratio, adv, 0.6)) == pytest.approx((-1.5 + 0.5) / 2)
    r = grpo.normalize_rewards(torch.tensor([1.0, 0.0]), eps=1.0)  # (R − 0.5) / (0.5 + 1)
    assert r.tolist() == pytest.approx([1 / 3, -1 / 3])
    assert grpo.grpo_advantage(torch.tensor([1.0, 0.0]), eps=1.0).tolist() == pytest.approx([1 / 3, -1 / 3])


def test_rank_rewards_stay_on_the_errors_device():
    """The reward table follows the errors' device (the "meta" device stands in for an accelerator here)."""
    r = grpo.rank_rewards(torch.zeros(2, 3, device="meta"))
    assert r.device.type == "meta" and tuple(r.shape) == (2, 3)
