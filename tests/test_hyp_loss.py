"""L_hyp: batch form vs a naive loop, leaf vs ancestors, extremes, autocast, gradients."""

import math

import pytest
import torch

from hyp2former.hyperbolic import HierarchicalProxies, HierarchicalProxyAnchorLoss, load_hierarchy
from hyp2former.hyperbolic import lorentz as L
from hyp2former.hyperbolic.loss import hierarchical_proxy_anchor_loss

CLASSES = ["cat", "dog", "car", "bus", "sky", "road"]
THINGS = ["cat", "dog", "car", "bus"]
TREE = {"root": {"object": {"animal": ["cat", "dog"], "vehicle": ["car", "bus"]},
                 "background": {"scene": ["sky", "road"]}, "ignored": []}}
C = 0.1


@pytest.fixture
def h():
    return load_hierarchy(TREE, CLASSES, THINGS)


def _naive(emb, labels, proxies, loss_mod):
    """Per-proxy loops over samples, straight from the supplement's formula."""
    pos_terms, neg_terms = [], []
    d = torch.stack([torch.stack([L.dist(e, p, C) for p in proxies]) for e in emb])
    for p in range(proxies.shape[0]):
        zp = [-loss_mod.alpha[p] * (-d[i, p] - loss_mod.delta) for i in range(len(emb))
              if loss_mod.positive[labels[i], p]]
        zn = [loss_mod.alpha[p] * (-d[i, p] + loss_mod.delta) for i in range(len(emb))
              if loss_mod.negative[labels[i], p]]
        if zp:
            pos_terms.append(torch.log(1 + sum(torch.exp(z) for z in zp)))
        if zn:
            neg_terms.append(torch.log(1 + sum(torch.exp(z) for z in zn)))
    return sum(pos_terms) / len(pos_terms) + sum(neg_terms) / len(neg_terms)


@pytest.mark.parametrize("leaf_only", [False, True])
def test_batch_form_equals_naive_loop(h, leaf_only):
    torch.manual_seed(0)
    loss = HierarchicalProxyAnchorLoss(h, leaf_only=leaf_only)
    proxies = HierarchicalProxies(h, 5)(C).double()
    emb = L.exp_map0(torch.randn(9, 5, dtype=torch.float64) * 0.7, C)
    labels = torch.tensor([0, 0, 1, 2, 3, 4, 5, h.ignored, 2])
    fast = hierarchical_proxy_anchor_loss(emb, labels, proxies, loss.positive, loss.negative,
                                          loss.alpha.double(), loss.delta, C)
    ref = _naive(emb, labels, proxies, loss)
    assert fast.item() == pytest.approx(ref.item(), rel=1e-6)  # the loss runs in float32


def test_positive_sets(h):
    loss = HierarchicalProxyAnchorLoss(h)
    cat = h.index("cat")
    pos = {h.names[i] for i in loss.positive[cat].nonzero().squeeze(1).tolist()}
    assert pos == {"cat", "animal", "object"}  # root excluded
    assert not loss.negative[cat, h.root] and not loss.positive[cat, h.root]
    assert {h.names[i] for i in loss.positive[h.ignored].nonzero().squeeze(1).tolist()} == {"ignored"}
    leaf = HierarchicalProxyAnchorLoss(h, leaf_only=True)
    assert {h.names[i] for i in leaf.positive[cat].nonzero().squeeze(1).tolist()} == {"cat"}
    assert not leaf.negative[cat, h.index("animal")]  # ancestors take no part
    assert leaf.alpha[cat] == 5.0 and leaf.alpha[h.index("animal")] == 2.5


def test_lower_at_the_right_leaf(h):
    torch.manual_seed(1)
    loss = HierarchicalProxyAnchorLoss(h)
    proxies = HierarchicalProxies(h, 6, init_std=1.0)(C)
    label = torch.tensor([h.index("cat")])
    at_cat = proxies[h.index("cat")][None]
    at_road = proxies[h.index("road")][None]
    f = lambda e: hierarchical_proxy_anchor_loss(e, label, proxies, loss.positive, loss.negative,  # noqa: E731
                                                 loss.alpha, loss.delta, C)
    assert f(at_cat).item() < f(at_road).item()


def test_ancestors_pulled_in_full_loss_ignored_in_leaf_only(h):
    torch.manual_seed(2)
    proxies = HierarchicalProxies(h, 6, init_std=1.0)(C).detach()
    label = torch.tensor([h.index("cat")])
    emb = L.exp_map0(torch.randn(1, 6), C)
    moved = proxies.clone()
    anc = h.index("animal")
    moved[anc] = proxies[anc] + 3.0  # move the ancestor proxy away
    for leaf_only, changes in ((False, True), (True, False)):
        m = HierarchicalProxyAnchorLoss(h, leaf_only=leaf_only)
        a = hierarchical_proxy_anchor_loss(emb, label, proxies, m.positive, m.negative, m.alpha, m.delta, C)
        b = hierarchical_proxy_anchor_loss(emb, label, moved, m.positive, m.negative, m.alpha, m.delta, C)
        assert (abs(a.item() - b.item()) > 1e-3) == changes
    # In the full loss the gradient pulls the embedding towards the ancestor.
    m = HierarchicalProxyAnchorLoss(h)
    e = emb.clone().requires_grad_()
    out = hierarchical_proxy_anchor_loss(e, label, proxies, m.positive, m.negative, m.alpha, m.delta, C)
    out.backward()
    step = e.detach() - 0.01 * e.grad
    assert L.dist(step, proxies[h.index("cat")], C) < L.dist(emb, proxies[h.index("cat")], C)


def test_proxies_ancestors_are_centroids_nearer_the_origin(h):
    torch.manual_seed(3)
    prox = HierarchicalProxies(h, 4, init_std=1.5)
    p = prox(C)
    kids = [h.index("cat"), h.index("dog")]
    ref = L.centroid(p[kids], torch.ones(1, 2), C)[0]
    torch.testing.assert_close(p[h.index("animal")], ref)
    assert L.dist0(p[h.index("animal")], C) < L.dist0(p[kids], C).max()
    # The root is the centroid of object, background and ignored.
    kids = [h.index("object"), h.index("background"), h.ignored]
    torch.testing.assert_close(p[h.root], L.centroid(p[kids], torch.ones(1, 3), C)[0])


@pytest.mark.parametrize("scale", [0.0, 1e-6, 1e2, 1e4])
def test_finite_loss_and_gradients_at_extremes(h, scale):
    torch.manual_seed(4)
    prox = HierarchicalProxies(h, 5)
    m = HierarchicalProxyAnchorLoss(h)
    v = (torch.randn(6, 5) * scale).requires_grad_()
    emb = L.exp_map0(v, C)
    out = hierarchical_proxy_anchor_loss(emb, torch.tensor([0, 1, 2, 3, 4, h.ignored]), prox(C),
                                         m.positive, m.negative, m.alpha, m.delta, C)
    assert torch.isfinite(out)
    out.backward()
    assert torch.isfinite(v.grad).all() and torch.isfinite(prox.tangent.grad).all()


def test_empty_batch_is_zero_with_a_gradient_path(h):
    prox = HierarchicalProxies(h, 5)
    m = HierarchicalProxyAnchorLoss(h)
    out = hierarchical_proxy_anchor_loss(torch.zeros(0, 5), torch.zeros(0, dtype=torch.long), prox(C),
                                         m.positive, m.negative, m.alpha, m.delta, C)
    assert out.item() == 0.0
    out.backward()


def test_bf16_autocast_equals_fp32(h):
    torch.manual_seed(5)
    prox = HierarchicalProxies(h, 8)
    m = HierarchicalProxyAnchorLoss(h)
    x = torch.randn(7, 8)
    labels = torch.tensor([0, 1, 2, 3, 4, 5, h.ignored])
    ref = hierarchical_proxy_anchor_loss(L.exp_map0(x, C), labels, prox(C), m.positive, m.negative,
                                         m.alpha, m.delta, C)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = hierarchical_proxy_anchor_loss(L.exp_map0(x.bfloat16(), C), labels, prox(C), m.positive,
                                             m.negative, m.alpha, m.delta, C)
    assert out.dtype == torch.float32
    assert out.item() == pytest.approx(ref.item(), rel=2e-2)


def test_leaf_only_is_proxy_anchor_on_learnable_proxies(h):
    m = HierarchicalProxyAnchorLoss(h, leaf_only=True)
    part = (m.positive | m.negative).any(0)
    assert part.tolist() == h.learnable.tolist()
    assert math.isclose(float(m.alpha[h.ignored]), 2.5)


@pytest.mark.parametrize("use_ignored", [True, False])
def test_all_stages_at_once_equal_stage_by_stage(h, use_ignored):
    """``stages_forward`` (one distance computation for every decoder stage) gives each stage's
    loss and gradients as ``forward`` per stage; stages with other sample counts are refused."""
    g = torch.Generator().manual_seed(3)
    b, q, d, s = 2, 6, 5, 4
    proxies = HierarchicalProxies(h, d)(C).detach().requires_grad_()
    emb = L.exp_map0(torch.randn(s, b, q, d, generator=g) * 0.7, C).requires_grad_()
    targets = [{"labels": torch.tensor([0, 2, 5])}, {"labels": torch.tensor([1, 4])}]
    indices = [[(torch.randperm(q, generator=g)[:len(t["labels"])], torch.randperm(len(t["labels"]), generator=g))
                for t in targets] for _ in range(s)]
    stages = [{"hyp_embed": emb[i], "hyp_proxies": proxies, "hyp_curvature": C} for i in range(s)]
    loss = HierarchicalProxyAnchorLoss(h, use_ignored=use_ignored)
    batched = loss.stages_forward(stages, targets, indices, 1.0)
    grads_b = torch.autograd.grad(sum(x["loss_hyp"] for x in batched), (emb, proxies))
    terms_b = list(loss.last_terms)
    loss.clear_diagnostics()
    single = [loss(st, targets, ind, 1.0) for st, ind in zip(stages, indices)]
    grads_s = torch.autograd.grad(sum(x["loss_hyp"] for x in single), (emb, proxies))
    for x, y in zip(batched, single):
        assert x["loss_hyp"].item() == pytest.approx(y["loss_hyp"].item(), rel=1e-6, abs=1e-7)
    for gb, gs in zip(grads_b, grads_s):
        assert torch.allclose(gb, gs, rtol=1e-5, atol=1e-7)
    assert len(terms_b) == s and all(torch.allclose(a[0], c[0]) for a, c in zip(terms_b, loss.last_terms))
    # the branch's stacked tensor of all stages (in the final stage's dict) gives the same
    with_stack = [{**stages[0], "hyp_embed_stages": emb}] + stages[1:]
    again = loss.stages_forward(with_stack, targets, indices, 1.0)
    assert all(torch.equal(x["loss_hyp"], y["loss_hyp"]) for x, y in zip(again, batched))
    if not use_ignored:  # a stage that matched fewer queries: other sample counts, one call per stage
        short = [list(indices[0])] + indices[1:]
        short[0][0] = (short[0][0][0][:1], short[0][0][1][:1])
        assert loss.stages_forward(stages, targets, short, 1.0) is None
