"""The inference speed-ups change no output beyond float round-off (benchmarks/bench_inference_hf.py
measures them)."""

from __future__ import annotations

import pytest
import torch
from detectron2.modeling import build_model
from detectron2.modeling.postprocessing import sem_seg_postprocess

from conftest import tiny_cfg


def _model(tiny_root, *opts: str):
    cfg = tiny_cfg(["MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD", "0.0", "MODEL.MASK_FORMER.TEST.SEMANTIC_ON",
                    "True", *opts])
    torch.manual_seed(0)
    return build_model(cfg).eval()


def _inputs(n: int = 2, h: int = 64, w: int = 96) -> list[dict]:
    g = torch.Generator().manual_seed(1)
    return [{"image": torch.randint(0, 256, (3, h, w), dtype=torch.uint8, generator=g), "height": h, "width": w}
            for _ in range(n)]


def test_upsampling_skips_only_an_identity_resize(tiny_root):
    """Output size = input size: the crop alone equals detectron2's crop + resize; a different
    output size still resizes."""
    model = _model(tiny_root)
    low = torch.randn(3, 17, 23)
    up = torch.nn.functional.interpolate(low[None], size=(68, 92), mode="bilinear", align_corners=False)[0]
    assert torch.equal(sem_seg_postprocess(up, (60, 90), 60, 90), up[:, :60, :90])
    x = _inputs(1, 60, 90)
    with torch.inference_mode():
        same = model(x)[0]["sem_seg"]
        x[0]["height"], x[0]["width"] = 120, 180
        bigger = model(x)[0]["sem_seg"]
    assert same.shape[-2:] == (60, 90) and bigger.shape[-2:] == (120, 180)


def test_competition_on_all_masks_in_place_equals_the_gathered_copy():
    """All queries kept: the competition reads the masks as given (no gathered copy) and does
    not modify them; the result equals the path that gathers a subset."""
    from hyp2former.modeling.postprocess import ImageMasks, PostProcessor

    g = torch.Generator().manual_seed(3)
    pp = PostProcessor(num_classes=4, thing_ids=[0, 1], object_mask_threshold=0.0, overlap_threshold=0.5)

    def inf(logits, masks):
        return pp.panoptic(ImageMasks.at_output_resolution(masks), pp.select_known(logits), None)

    logits = torch.randn(6, 5, generator=g)
    logits[:, -1] = -10  # every query kept
    masks = torch.randn(6, 24, 32, generator=g) * 4
    before = masks.clone()
    pan_all, info_all = inf(logits, masks)
    assert torch.equal(masks, before)
    # The same queries inside a larger mask stack (one extra row): the gathered-copy path.
    stack = torch.cat([masks, torch.randn(1, 24, 32, generator=g)])
    logits7 = torch.cat([logits, torch.full((1, 5), -10.0)])
    logits7[-1, -1] = 10  # the extra query is "no object"
    pan_sub, info_sub = inf(logits7, stack)
    assert torch.equal(pan_all, pan_sub) and info_all == info_sub and info_all


def test_pixel_decoder_outputs_are_contiguous_nchw(tiny_root):
    model = _model(tiny_root)
    with torch.inference_mode():
        feats = model.backbone(model.preprocess(_inputs(1)).tensor)
        mask_features, low, scales = model.sem_seg_head.pixel_decoder.forward_features(feats)
    assert all(t.is_contiguous() for t in [mask_features, low, *scales])


def test_compiled_network_equals_eager_within_round_off(tiny_root):
    """``MODEL.COMPILE True``: torch.compile (CPU inductor) of the backbone and the head; the
    network's outputs equal eager float32's within float round-off, the panoptic result is the
    same, and the state dict keeps the modules' own keys."""
    eager = _model(tiny_root)
    compiled = _model(tiny_root, "MODEL.COMPILE", "True")
    _assert_same_network(eager, compiled)
    assert compiled._compiled is not None


def _assert_same_network(eager, other) -> None:
    """``other`` given ``eager``'s weights: the state dict keeps its keys, the network's outputs
    equal eager's within round-off (1e-4) and the panoptic result is the same."""
    other.load_state_dict(eager.state_dict())
    assert list(other.state_dict()) == list(eager.state_dict())
    x = _inputs(1, 64, 96)
    images = eager.preprocess(x)
    with torch.inference_mode():
        a, b = eager.network_outputs(images), other.network_outputs(images)
        pa, pb = eager(x)[0]["panoptic_seg"], other(x)[0]["panoptic_seg"]
    for key in ("pred_logits", "pred_masks"):
        assert torch.allclose(a[key], b[key], rtol=1e-4, atol=1e-4), (key, (a[key] - b[key]).abs().max())
    assert torch.equal(pa[0], pb[0]) and [s["category_id"] for s in pa[1]] == [s["category_id"] for s in pb[1]]
    assert list(other.state_dict()) == list(eager.state_dict())


def _random_norms(module: torch.nn.Module, seed: int = 0) -> None:
    """Give every batch norm of ``module`` (frozen or not) random statistics and affine terms."""
    from detectron2.layers import FrozenBatchNorm2d

    g = torch.Generator().manual_seed(seed)
    for m in module.modules():
        if isinstance(m, (FrozenBatchNorm2d, torch.nn.BatchNorm2d)):
            n = m.num_features
            with torch.no_grad():
                m.weight.copy_(torch.rand(n, generator=g) + 0.5)
                m.bias.copy_(torch.randn(n, generator=g))
                m.running_mean.copy_(torch.randn(n, generator=g))
                m.running_var.copy_(torch.rand(n, generator=g) + 0.1)


def test_folding_frozen_norms_keeps_both_layouts_outputs_and_leaves_the_module_alone():
    """detectron2's ``Conv2d(norm=...)`` and a convolution followed by the norm in a Sequential
    (with and without a bias; frozen and eval-mode batch norms) fold into one convolution each:
    the outputs equal the unfolded ones within round-off, the norms are gone from the copy, and
    the original keeps its own."""
    from detectron2.layers import Conv2d, FrozenBatchNorm2d
    from torch import nn

    from hyp2former.modeling.inference_copy import fold_batchnorm

    torch.manual_seed(0)
    net = nn.Sequential(Conv2d(3, 8, 3, padding=1, bias=False, norm=FrozenBatchNorm2d(8), activation=nn.ReLU()),
                        nn.Conv2d(8, 6, 3, stride=2, groups=2), FrozenBatchNorm2d(6), nn.ReLU6(),
                        nn.Sequential(nn.Conv2d(6, 5, 1, bias=False), nn.BatchNorm2d(5)),
                        nn.Conv2d(5, 4, 1), nn.GroupNorm(2, 4)).eval()
    _random_norms(net)
    before = {k: v.clone() for k, v in net.state_dict().items()}
    folded, count = fold_batchnorm(net)
    assert count == 3
    assert not any(isinstance(m, (FrozenBatchNorm2d, nn.BatchNorm2d)) for m in folded.modules())
    assert isinstance(folded[-1], nn.GroupNorm)  # a norm that is not frozen is left alone
    x = torch.randn(2, 3, 17, 19)
    with torch.inference_mode():
        want, got = net(x), folded(x)
    assert (want - got).abs().max() < 1e-5 * max(1.0, want.abs().max().item())
    assert net.state_dict().keys() == before.keys()
    assert all(torch.equal(v, before[k]) for k, v in net.state_dict().items())


@pytest.mark.parametrize("opts", [("MODEL.FOLD_NORMS", "True"), ("MODEL.CHANNELS_LAST", "True"),
                                  ("MODEL.FOLD_NORMS", "True", "MODEL.CHANNELS_LAST", "True")])
def test_the_backbones_inference_copy_equals_the_model_and_follows_new_weights(tiny_root, opts):
    """``MODEL.FOLD_NORMS`` / ``MODEL.CHANNELS_LAST``: the network's outputs equal the plain
    model's within round-off, the panoptic result is the same, the state dict keeps its keys, and
    weights loaded after a first inference are the ones the next inference copies."""
    eager = _model(tiny_root)
    _random_norms(eager.backbone)
    rewritten = _model(tiny_root, *opts)
    _assert_same_network(eager, rewritten)
    assert (rewritten._inference_backbone.folded > 0) == ("MODEL.FOLD_NORMS" in opts)
    _random_norms(eager.backbone, seed=1)
    _assert_same_network(eager, rewritten)  # new weights loaded after a first inference
