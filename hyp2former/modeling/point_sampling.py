"""Random mask points of the matcher and the mask losses, drawn per image from per-sample seeds.

Mask2Former draws its points from the global random stream, so the points of an image depend on
what else is in the batch and on which process it is: two processes never train like one on
the union of their batches. Here each image may carry a ``seed`` (the training stream puts a
``sample_seed`` in every sample, from the run's seed and the sample's position in the stream;
the meta-architecture copies it into the image's target). The points of image ``b`` for
purpose ``stream`` (matcher / losses of decoder stage ``i``) are then drawn from a generator
seeded by ``(seed_b, stream)``: the same points for the same sample wherever it is trained.
Images without a seed draw from the global stream, as before.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from detectron2.projects.point_rend.point_features import point_sample
from torch import Tensor

__all__ = ["point_generators", "rand_points", "uncertain_point_coords", "matcher_stream", "loss_stream"]


def _mix(seed: int, stream: int) -> int:
    """A 63-bit seed from ``(seed, stream)`` (SplitMix64 finaliser)."""
    z = (int(seed) * 0x9E3779B97F4A7C15 + int(stream) * 0xD1B54A32D192ED03 + 0x2545F4914F6CDD1D)
    z &= 0xFFFFFFFFFFFFFFFF
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & 0xFFFFFFFFFFFFFFFF
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & 0xFFFFFFFFFFFFFFFF
    return (z ^ (z >> 31)) & 0x7FFFFFFFFFFFFFFF


def matcher_stream(stage: int) -> int:
    """The stream id of the matcher's points at decoder stage ``stage`` (0 = final)."""
    return 2 * stage


def loss_stream(stage: int) -> int:
    """The stream id of the mask losses' points at decoder stage ``stage`` (0 = final)."""
    return 2 * stage + 1


def point_generators(targets: Sequence[dict], stream: int, device: torch.device) -> list[torch.Generator | None]:
    """Per image, a generator seeded by ``(target["seed"], stream)``, or ``None`` without a seed."""
    out: list[torch.Generator | None] = []
    for t in targets:
        seed = t.get("seed")
        if seed is None:
            out.append(None)
            continue
        g = torch.Generator(device=device)
        g.manual_seed(_mix(int(seed), stream))
        out.append(g)
    return out


def rand_points(n: int, num_points: int, generator: torch.Generator | None, device: torch.device) -> Tensor:
    """``[n, num_points, 2]`` uniform coordinates in ``[0, 1]²``."""
    return torch.rand(n, num_points, 2, generator=generator, device=device)


def uncertain_point_coords(
    logits: Tensor,
    uncertainty: Callable[[Tensor], Tensor],
    num_points: int,
    oversample_ratio: float,
    importance_sample_ratio: float,
    counts: Sequence[int],
    generators: Sequence[torch.Generator | None] | None = None,
) -> Tensor:
    """PointRend's training points: the most uncertain of an oversampled set, plus uniform ones.

    Args:
        logits: ``[N, 1, H, W]`` mask logits of the matched predictions, image by image.
        uncertainty: ``[N, 1, P]`` point logits -> ``[N, 1, P]`` uncertainty (higher = keep).
        num_points: points per mask.
        oversample_ratio: ``>= 1``; ``int(num_points · oversample_ratio)`` candidates per mask.
        importance_sample_ratio: share of the points taken by uncertainty, in ``[0, 1]``.
        counts: masks per image (summing to ``N``), for the per-image generators.
        generators: per image (``None``, or no list: the global stream).

    Returns:
        ``[N, num_points, 2]`` coordinates in ``[0, 1]²``.
    """
    device = logits.device
    n = logits.shape[0]
    num_sampled = int(num_points * oversample_ratio)
    num_uncertain = int(importance_sample_ratio * num_points)
    num_random = num_points - num_uncertain
    if n == 0 or sum(counts) != n:
        raise ValueError(f"uncertain_point_coords: counts {list(counts)} must sum to the {n} masks (> 0)")
    if generators is None:
        generators = [None] * len(counts)
    cand = torch.cat([rand_points(k, num_sampled, g, device) for k, g in zip(counts, generators)])
    point_logits = point_sample(logits, cand, align_corners=False)  # [N, 1, S]
    score = uncertainty(point_logits)[:, 0, :]
    idx = torch.topk(score, k=num_uncertain, dim=1).indices  # [N, num_uncertain]
    picked = torch.gather(cand, 1, idx[..., None].expand(-1, -1, 2))
    if num_random > 0:
        extra = torch.cat([rand_points(k, num_random, g, device) for k, g in zip(counts, generators)])
        picked = torch.cat([picked, extra], dim=1)
    return picked
