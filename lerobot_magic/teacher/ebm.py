"""EBM head of the Teacher: E_Theta(s, tau) -> scalar energy, low for expert segments.

Spectral normalisation on every layer keeps E Lipschitz (a condition of Proposition 1). Training is
InfoNCE (Oord et al. 2018) with the positive at index 0 and K negatives: logits = -E / temperature,
cross-entropy to class 0. The reward is R_EBM = -E / temperature, the same scale as the logits.
A spectrally normalised net is 1-Lipschitz, so energies of nearby segments differ by at most their
distance; the temperature (default 0.1) is what lets near-miss negatives get a clearly lower score.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from lerobot_magic.nn import mlp


class EnergyHead(nn.Module):
    def __init__(self, state_dim: int, segment_dim: int, hidden_dim: int, num_layers: int = 3):
        super().__init__()
        self.net = mlp(state_dim + segment_dim, hidden_dim, 1, num_layers, spectral_norm=True)

    def forward(self, s: Tensor, tau: Tensor) -> Tensor:
        """s (B, S), tau (B, ..., H, 10) -> energy (B, ...)."""
        extra = tau.shape[1:-2]
        s = s.reshape(s.shape[0], *([1] * len(extra)), s.shape[-1]).expand(*tau.shape[:-2], s.shape[-1])
        return self.net(torch.cat([s, tau.flatten(-2)], dim=-1)).squeeze(-1)


def infonce_loss(energy_pos: Tensor, energy_neg: Tensor, temperature: float = 1.0,
                 valid: Tensor | None = None) -> tuple[Tensor, dict]:
    """energy_pos (B,), energy_neg (B, K) -> loss and the accuracy of ranking the positive first.
    `valid` (B, K) drops negatives that are no negatives (a copy of their positive)."""
    if energy_neg.ndim != 2 or energy_neg.shape[0] != energy_pos.shape[0]:
        raise ValueError(f"energy_neg must be (B, K) with B={energy_pos.shape[0]}; got {tuple(energy_neg.shape)}")
    logits_neg = -energy_neg / temperature
    if valid is not None:
        logits_neg = logits_neg.masked_fill(~valid, float("-inf"))
    logits = torch.cat([-energy_pos[:, None] / temperature, logits_neg], dim=1)
    target = torch.zeros(logits.shape[0], dtype=torch.long, device=logits.device)
    loss = nn.functional.cross_entropy(logits, target)
    accuracy = (logits[:, 0] > logits[:, 1:].max(1).values).float().mean()  # ties do not count
    return loss, {"infonce_loss": loss.item(), "infonce_accuracy": accuracy.item()}
