"""The Brain's dual critic: Q_task learns from R_env only, Q_shaped from R_env + beta_t R_T.

Each is a twin Q (clipped double Q, Fujimoto et al. 2018) over (s, g) with a Polyak-averaged target.
Segments are the critic's time step: one transition spans the steps a segment executed, so rewards
are discounted within the segment and the bootstrap uses gamma^(steps executed)
(learner/objective.py::bootstrap_discount, the one rule offline and online).
"""

from __future__ import annotations

import copy

import torch
from torch import Tensor, nn

from lerobot_magic.nn import mlp
from lerobot_magic.segments import SUBGOAL_DIM, canonical_subgoal


class TwinQ(nn.Module):
    def __init__(self, state_dim: int, hidden_dim: int, num_layers: int = 2):
        super().__init__()
        self.q1 = mlp(state_dim + SUBGOAL_DIM, hidden_dim, 1, num_layers, layer_norm=True)
        self.q2 = mlp(state_dim + SUBGOAL_DIM, hidden_dim, 1, num_layers, layer_norm=True)

    def forward(self, s: Tensor, g: Tensor) -> Tensor:
        """(2, B): both heads, scoring g as the robot executes it (a raw Brain sample and an exact demo
        subgoal that mean the same motion get the same value; segments.canonical_subgoal)."""
        x = torch.cat([s, canonical_subgoal(g)], dim=-1)
        return torch.stack([self.q1(x).squeeze(-1), self.q2(x).squeeze(-1)])


class DualCritic(nn.Module):
    def __init__(self, state_dim: int, hidden_dim: int, num_layers: int = 2):
        super().__init__()
        self.q_task = TwinQ(state_dim, hidden_dim, num_layers)
        self.q_shaped = TwinQ(state_dim, hidden_dim, num_layers)
        self.q_task_target = copy.deepcopy(self.q_task).requires_grad_(False)
        self.q_shaped_target = copy.deepcopy(self.q_shaped).requires_grad_(False)

    @torch.no_grad()
    def update_targets(self, tau: float, task_only: bool = False) -> None:
        """Polyak-average the target critics towards the online ones (only Q_task's with `task_only`)."""
        pairs = [(self.q_task, self.q_task_target)] + ([] if task_only else [(self.q_shaped, self.q_shaped_target)])
        for net, target in pairs:
            for p, p_t in zip(net.parameters(), target.parameters()):
                p_t.lerp_(p, tau)

    def task_value_gradient(self, s: Tensor, g: Tensor) -> Tensor:
        """grad_g min(Q_task^1, Q_task^2) at (s, g): the direction of increasing task value."""
        g = g.detach().requires_grad_(True)
        with torch.enable_grad():
            q = self.q_task(s.detach(), g).min(0).values
            (grad,) = torch.autograd.grad(q.sum(), g)
        return grad


def segment_return(rewards: Tensor, gamma: float, is_pad: Tensor | None = None) -> Tensor:
    """sum_k gamma^k r_k over a segment's H rewards (B, H); padded steps (after the episode) count 0."""
    if is_pad is not None:
        rewards = rewards.masked_fill(is_pad, 0.0)
    discounts = gamma ** torch.arange(rewards.shape[-1], device=rewards.device, dtype=rewards.dtype)
    return (rewards * discounts).sum(-1)


def td_loss(q: Tensor, target: Tensor) -> Tensor:
    """Mean squared TD error summed over the twin heads; q (2, B), target (B,)."""
    return (q - target.detach()[None]).pow(2).mean(1).sum()
