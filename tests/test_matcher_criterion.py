import pytest
import torch

from hyp2former.modeling.criterion import SetCriterion
from hyp2former.modeling.matcher import HungarianMatcher


def _masks():
    m = torch.zeros(3, 16, 16)
    m[0, :8] = 1  # top half
    m[1, 8:] = 1  # bottom half
    m[2, :, :8] = 1  # left half
    return m


def test_matcher_finds_the_optimal_assignment():
    tgt = _masks()
    # Query 0 predicts target 2, query 2 target 0, query 1 garbage; classes agree.
    pred = torch.full((1, 3, 16, 16), -10.0)
    pred[0, 0] = tgt[2] * 20 - 10
    pred[0, 2] = tgt[0] * 20 - 10
    logits = torch.full((1, 3, 4), -5.0)
    logits[0, 0, 2] = 5
    logits[0, 2, 1] = 5
    targets = [{"labels": torch.tensor([1, 3]), "masks": tgt[[0, 2]]}]
    (rows, cols), = HungarianMatcher(1, 1, 1, num_points=256)({"pred_logits": logits, "pred_masks": pred}, targets)
    pairs = sorted(zip(rows.tolist(), cols.tolist()))
    assert pairs == [(0, 1), (2, 0)]


def test_matcher_class_cost_breaks_mask_ties():
    tgt = _masks()[:1]
    pred = (tgt * 20 - 10).expand(2, -1, -1)[None].clone()  # two identical mask predictions
    logits = torch.zeros(1, 2, 3)
    logits[0, 1, 0] = 8.0  # query 1 is confident in the target's class 0
    (rows, cols), = HungarianMatcher(1, 1, 1, num_points=200)(
        {"pred_logits": logits, "pred_masks": pred}, [{"labels": torch.tensor([0]), "masks": tgt}]
    )
    assert rows.tolist() == [1] and cols.tolist() == [0]


def test_matcher_handles_images_without_targets():
    out = {"pred_logits": torch.randn(1, 4, 3), "pred_masks": torch.randn(1, 4, 8, 8)}
    (rows, cols), = HungarianMatcher(1, 1, 1, num_points=16)(
        out, [{"labels": torch.zeros(0, dtype=torch.long), "masks": torch.zeros(0, 8, 8)}]
    )
    assert rows.numel() == 0 and cols.numel() == 0


def test_criterion_overfits_one_image():
    torch.manual_seed(0)
    tgt = _masks()
    targets = [{"labels": torch.tensor([0, 2, 1]), "masks": tgt}]
    logits = torch.zeros(1, 5, 4, requires_grad=True)
    masks = torch.zeros(1, 5, 16, 16, requires_grad=True)
    crit = SetCriterion(
        3, HungarianMatcher(2, 5, 5, num_points=128),
        {"loss_ce": 2, "loss_mask": 5, "loss_dice": 5}, eos_coef=0.1, num_points=128,
        oversample_ratio=3.0, importance_sample_ratio=0.75,
    )
    opt = torch.optim.Adam([logits, masks], lr=0.3)
    first = None
    for _ in range(40):
        losses = crit({"pred_logits": logits, "pred_masks": masks}, targets)
        total = sum(losses[k] * crit.weight_dict[k] for k in losses)
        first = first if first is not None else total.item()
        opt.zero_grad()
        total.backward()
        opt.step()
    assert total.item() < 0.2 * first
    # The matched queries now predict the right classes.
    assert set(logits[0].argmax(-1).tolist()) >= {0, 1, 2}


def test_criterion_without_targets_is_finite():
    crit = SetCriterion(
        3, HungarianMatcher(1, 1, 1, num_points=16), {"loss_ce": 1, "loss_mask": 1, "loss_dice": 1},
        eos_coef=0.1, num_points=16, oversample_ratio=3.0, importance_sample_ratio=0.75,
    )
    masks = torch.randn(1, 4, 8, 8, requires_grad=True)
    out = {"pred_logits": torch.randn(1, 4, 4, requires_grad=True), "pred_masks": masks}
    losses = crit(out, [{"labels": torch.zeros(0, dtype=torch.long), "masks": torch.zeros(0, 8, 8)}])
    assert all(torch.isfinite(v) for v in losses.values())
    sum(losses.values()).backward()


# ---------------------------------------------------------------- per-sample seeded points
def _crit(num_points: int = 64) -> SetCriterion:
    return SetCriterion(
        3, HungarianMatcher(1, 1, 1, num_points=num_points), {"loss_ce": 1, "loss_mask": 1, "loss_dice": 1},
        eos_coef=0.1, num_points=num_points, oversample_ratio=3.0, importance_sample_ratio=0.75,
    )


def _batch(b: int, seed: int = 0) -> tuple[dict, list[dict]]:
    g = torch.Generator().manual_seed(seed)
    out = {"pred_logits": torch.randn(b, 5, 4, generator=g), "pred_masks": torch.randn(b, 5, 16, 16, generator=g)}
    targets = [{"labels": torch.tensor([i % 3, (i + 1) % 3]),
                "masks": (torch.rand(2, 16, 16, generator=g) > 0.5).float(), "seed": 1000 + i} for i in range(b)]
    return out, targets


def test_seeded_points_do_not_depend_on_the_batch_or_the_global_stream():
    """With a seed per image, each image's matching and mask losses are the same alone or in a
    batch, whatever the global random state: the basis of DDP = one process on the union."""
    crit = _crit()
    out, targets = _batch(3)
    torch.manual_seed(1)
    whole = crit(out, targets)
    torch.manual_seed(2)
    parts = [crit({k: v[i: i + 1] for k, v in out.items()}, targets[i: i + 1]) for i in range(3)]
    for key in ("loss_mask", "loss_dice"):  # per-mask sums / num_masks: the batch's is the parts' mean
        assert torch.allclose(whole[key], sum(p[key] for p in parts) / 3, rtol=1e-6, atol=1e-7), key
    # Without seeds the points come from the global stream: another state, other losses.
    unseeded = [{k: v for k, v in t.items() if k != "seed"} for t in targets]
    torch.manual_seed(3)
    a = crit(out, unseeded)["loss_mask"]
    torch.manual_seed(4)
    assert not torch.allclose(a, crit(out, unseeded)["loss_mask"])


def test_weighted_ce_normaliser_is_the_weight_sum():
    """``ce_norm`` = Σ class weights (matched 1, the rest eos_coef) gives torch's weighted mean."""
    crit = _crit()
    out, targets = _batch(2)
    indices = crit.matcher(out, targets)
    mean = crit.loss_labels(out, targets, indices, 1.0)["loss_ce"]
    norm = crit.ce_weight_sum(5, targets)
    assert norm == pytest.approx(2 * 2 + 0.1 * (2 * 5 - 2 * 2))
    assert torch.allclose(crit.loss_labels(out, targets, indices, 1.0, norm)["loss_ce"], mean, rtol=1e-6)


def test_uncertain_points_keep_the_most_uncertain_candidates():
    from hyp2former.modeling.point_sampling import point_generators, uncertain_point_coords

    logits = torch.full((1, 1, 32, 32), 10.0)
    logits[..., :, 8:24] = 0.0  # uncertain band: the middle half of the columns
    gens = point_generators([{"seed": 5}], 1, torch.device("cpu"))
    pts = uncertain_point_coords(logits, lambda x: -x.abs(), 40, 3.0, 1.0, [1], gens)
    assert pts.shape == (1, 40, 2)
    x = pts[0, :, 0] * 32 - 0.5  # pixel centres (align_corners=False)
    assert bool(((x > 7) & (x < 24)).all())  # the 40 of 120 candidates kept all lie in the band
    again = uncertain_point_coords(logits, lambda x: -x.abs(), 40, 3.0, 1.0, [1],
                                   point_generators([{"seed": 5}], 1, torch.device("cpu")))
    assert torch.equal(pts, again)
    with pytest.raises(ValueError, match="counts"):
        uncertain_point_coords(logits, lambda x: -x.abs(), 40, 3.0, 1.0, [2], gens)
