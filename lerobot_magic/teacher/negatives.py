"""Negatives for the Teacher's InfoNCE: what an expert segment must score higher than.

Structured (K = 4, one of each kind, in this order), each a plausible-looking but wrong segment for
the same state:
  0 time-shifted   the expert's own segment starting H/2 steps later (right motion, wrong moment)
  1 SE(3)-perturbed the expert segment bent by a rigid motion that grows along the segment
                   (3-8 cm, 0.2-0.5 rad at the end): near-miss geometry
  2 other-episode  an expert segment from another sample of the batch: expert-like, wrong state
  3 reversed       the expert segment played backwards and re-anchored at the current pose:
                   right places, wrong direction
Naive (ablation A7): K segments from other samples of the batch (in-batch shuffles), the standard
InfoNCE choice, which only teaches "this state vs another state".
"""

from __future__ import annotations

import torch
from torch import Tensor

from lerobot_magic import se3

NUM_STRUCTURED = 4
NEGATIVE_NAMES = {
    "structured": ("time_shifted", "se3_perturbed", "other_episode", "reversed"),
    "naive": tuple(f"shuffle{k}" for k in range(NUM_STRUCTURED)),
}


def _random_unit(shape: tuple[int, ...], generator: torch.Generator | None, like: Tensor) -> Tensor:
    v = torch.randn(*shape, 3, generator=generator, device=like.device, dtype=like.dtype)
    return v / v.norm(dim=-1, keepdim=True).clamp_min(1e-8)


def _uniform(shape, low, high, generator, like):
    return low + (high - low) * torch.rand(*shape, generator=generator, device=like.device, dtype=like.dtype)


def se3_perturb(tau: Tensor, position_scale: float, generator: torch.Generator | None = None,
                translation_m: tuple[float, float] = (0.03, 0.08),
                rotation_rad: tuple[float, float] = (0.2, 0.5)) -> Tensor:
    """Apply exp(f * xi) with f = k / H to pose k: the segment starts right and drifts off."""
    B, H, _ = tau.shape
    frac = torch.arange(1, H + 1, device=tau.device, dtype=tau.dtype) / H  # (H,)
    dp = _random_unit((B,), generator, tau) * _uniform((B, 1), *translation_m, generator, tau) / position_scale
    dw = _random_unit((B,), generator, tau) * _uniform((B, 1), *rotation_rad, generator, tau)
    R_delta = se3.axis_angle_to_matrix(frac[None, :, None] * dw[:, None])  # (B, H, 3, 3)
    R = R_delta @ se3.rotation_6d_to_matrix(tau[..., 3:9])
    pos = tau[..., :3] + frac[None, :, None] * dp[:, None]
    return torch.cat([pos, se3.matrix_to_rotation_6d(R), tau[..., 9:]], dim=-1)


def reverse(tau: Tensor) -> Tensor:
    """Play the segment backwards, shifted so it starts where the original starts (relative positions
    are measured from the current TCP, so the first pose of both is near 0)."""
    rev = tau.flip(1)
    shift = tau[:, :1, :3] - rev[:, :1, :3]
    return torch.cat([rev[..., :3] + shift, rev[..., 3:]], dim=-1)


def other_episode(tau: Tensor, generator: torch.Generator | None = None) -> Tensor:
    """A different sample's segment for every row (a random derangement by cyclic shift)."""
    B = tau.shape[0]
    if B < 2:
        raise ValueError("other-episode negatives need a batch of at least 2 segments")
    shift = int(torch.randint(1, B, (1,), generator=generator).item())
    return tau.roll(shift, dims=0)


def structured_negatives(tau: Tensor, tau_shifted: Tensor, position_scale: float,
                         generator: torch.Generator | None = None) -> Tensor:
    """(B, H, 10) expert segments + their time-shifted twins -> (B, 4, H, 10)."""
    if tau_shifted.shape != tau.shape:
        raise ValueError(f"tau_shifted must match tau's shape {tuple(tau.shape)}; got {tuple(tau_shifted.shape)}")
    return torch.stack(
        [tau_shifted, se3_perturb(tau, position_scale, generator), other_episode(tau, generator), reverse(tau)],
        dim=1,
    )


def naive_negatives(tau: Tensor, num_negatives: int = NUM_STRUCTURED,
                    generator: torch.Generator | None = None) -> Tensor:
    """(B, H, 10) -> (B, K, H, 10) of in-batch shuffles (ablation A7)."""
    return torch.stack([other_episode(tau, generator) for _ in range(num_negatives)], dim=1)
