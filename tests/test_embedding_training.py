"""Training with L_hyp moves query embeddings towards their leaf and ancestor proxies."""

import torch
from detectron2.data import build_detection_train_loader
from detectron2.modeling import build_model

import hyp2former
from conftest import tiny_cfg
from hyp2former.hyperbolic import lorentz


def _mean_distances(model, batches):
    """Mean distance of matched query embeddings to their GT leaf and to its parent."""
    hyp = model.hyperbolic
    h = hyp.hierarchy
    leaf_d, parent_d = [], []
    with torch.no_grad():
        for data in batches:
            images = model.preprocess(data)
            out = hyp(model.sem_seg_head(model.backbone(images.tensor)))
            targets = model.prepare_targets([x["instances"] for x in data], images)
            indices = model.criterion.matcher(out, targets)
            c = hyp.curvature()
            for b, (src, tgt) in enumerate(indices):
                labels = targets[b]["labels"][tgt]
                emb = out["hyp_embed"][b, src]
                prox = out["hyp_proxies"]
                leaf_d.append(lorentz.dist(emb, prox[labels], c))
                parent_d.append(lorentz.dist(emb, prox[h.parent[labels]], c))
    return torch.cat(leaf_d).mean().item(), torch.cat(parent_d).mean().item()


def test_l_hyp_pulls_embeddings_to_leaf_and_ancestor(tiny_root, capsys):
    torch.manual_seed(0)
    cfg = tiny_cfg(["MODEL.HYP2FORMER.EMBED_HEAD.DIM", "16", "SOLVER.BASE_LR", "0.001", "SOLVER.IMS_PER_BATCH", "4",
                    "INPUT.MIN_SCALE", "1.0", "INPUT.MAX_SCALE", "1.0"], base="configs/shapes_ow/hyp2former_mnv2.yaml")
    model = build_model(cfg)
    opt = hyp2former.build_optimizer(cfg, model)
    loader = iter(build_detection_train_loader(cfg, mapper=hyp2former.build_mapper(cfg, True)))
    probe = [next(loader) for _ in range(3)]
    model.eval()
    before = _mean_distances(model, probe)
    model.train()
    for _ in range(200):
        losses = model(next(loader))
        opt.zero_grad()
        sum(losses.values()).backward()
        opt.step()
    model.eval()
    after = _mean_distances(model, probe)
    with capsys.disabled():
        print(f"\n[L_hyp] mean distance to leaf {before[0]:.3f} -> {after[0]:.3f}, "
              f"to parent {before[1]:.3f} -> {after[1]:.3f} (200 steps)")
    assert after[0] < 0.7 * before[0]
    assert after[1] < before[1]
