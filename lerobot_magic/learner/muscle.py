"""Muscle (f_psi): a conditional flow model of trajectory segments tau given (s, g).

Departure from ActionFlow (Funk et al. 2024), written down in DESIGN.md: ActionFlow integrates an
SE(3)-invariant transformer flow on the group. Here the flow runs in the segment encoding of
`lerobot_magic.segments` (translations relative to the current TCP, continuous 6-D rotations), which is
SE(3)-aware (translation invariant, singularity free) and small enough to train on a CPU.

`sample(..., differentiable=True)` integrates with the subgoal g in the autograd graph, so the
coupling gets J^T v = (d tau / d g)^T v with one vector-Jacobian product.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from lerobot_magic import flow_matching as fm
from lerobot_magic.segments import POSE_DIM, SUBGOAL_DIM


class Muscle(nn.Module):
    def __init__(self, state_dim: int, horizon: int, hidden_dim: int, num_layers: int = 3, num_flow_steps: int = 10):
        super().__init__()
        self.horizon = horizon
        self.num_flow_steps = num_flow_steps
        self.velocity = fm.MLPVelocity(horizon * POSE_DIM, state_dim + SUBGOAL_DIM, hidden_dim, num_layers)

    def loss(self, s: Tensor, g: Tensor, tau: Tensor) -> tuple[Tensor, dict]:
        """Conditional flow matching on expert segments tau (B, H, 10)."""
        path = fm.sample_path(tau.flatten(1))
        v = self.velocity(path.x_t, path.t, torch.cat([s, g], dim=-1))
        loss = fm.flow_matching_loss(v, path)
        return loss, {"fm_loss": loss.item()}

    def sample(self, s: Tensor, g: Tensor, noise: Tensor | None = None, differentiable: bool = False) -> Tensor:
        if noise is None:
            noise = torch.randn(s.shape[0], self.horizon * POSE_DIM, device=s.device, dtype=s.dtype)
        cond = torch.cat([s, g], dim=-1)
        x_1 = fm.integrate(lambda x, t: self.velocity(x, t, cond), noise, self.num_flow_steps,
                           differentiable=differentiable)
        return x_1.view(-1, self.horizon, POSE_DIM)

    def pullback(self, s: Tensor, g: Tensor, direction_fn, noise: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """v_g = J^T v~(tau) with J = d tau / d g at (s, g): one VJP through the differentiable sampler.

        `direction_fn(tau) -> v~` gives the trajectory-space direction at the generated segment (the
        Teacher's v~_T). Returns (v_g (B, 10), tau (B, H, 10)). The noise is drawn once, so tau(g) is a
        deterministic function of g for this call.
        """
        if noise is None:
            noise = torch.randn(s.shape[0], self.horizon * POSE_DIM, device=s.device, dtype=s.dtype)
        g = g.detach().requires_grad_(True)
        with torch.enable_grad():
            tau = self.sample(s.detach(), g, noise=noise, differentiable=True)
            v_tau = direction_fn(tau.detach()).detach()
            (v_g,) = torch.autograd.grad(tau, g, grad_outputs=v_tau.reshape(tau.shape))
        return v_g, tau.detach()
