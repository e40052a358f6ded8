"""Muscle (f_psi): a conditional flow model of trajectory segments tau given (s, g).

Departure from ActionFlow (Funk et al. 2024), written down in DESIGN.md: ActionFlow integrates an
SE(3)-invariant transformer flow on the group. Here the flow runs in the segment encoding of
`lerobot_magic.segments` (translations relative to the current TCP, continuous 6-D rotations), which is
SE(3)-aware (translation invariant, singularity free) and small enough to train on a CPU.

The flow models the *residual* of the segment from `segments.interpolation_prior` (the straight
SE(3) path from the current TCP pose to g): expert segments are close to that path, so the residual
is small and a small network learns it quickly; the prior also carries g's gradient directly. For
the same reason the flow starts from narrow noise (`noise_std` = 0.1 by default) and its network
predicts the segment rather than the velocity (`MLPVelocity(prediction="data")`): a velocity MLP over
160-D segments learned to pass x_t through so slowly that, after 1000 steps on the PickCube demos,
its samples still carried the source noise (2 cm error with the true subgoal).

`sample(..., differentiable=True)` integrates with the subgoal g in the autograd graph, so the
coupling gets J^T v = (d tau / d g)^T v with one vector-Jacobian product.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from lerobot_magic import flow_matching as fm
from lerobot_magic.segments import POSE_DIM, SUBGOAL_DIM, interpolation_prior


class Muscle(nn.Module):
    def __init__(self, state_dim: int, horizon: int, hidden_dim: int, num_layers: int = 3, num_flow_steps: int = 10,
                 noise_std: float = 0.1):
        super().__init__()
        self.horizon = horizon
        self.noise_std = noise_std
        self.num_flow_steps = num_flow_steps
        self.velocity = fm.MLPVelocity(horizon * POSE_DIM, state_dim + SUBGOAL_DIM, hidden_dim, num_layers,
                                       prediction="data")

    def loss(self, s: Tensor, g: Tensor, tcp_pose: Tensor, tau: Tensor) -> tuple[Tensor, dict]:
        """Conditional flow matching on the residuals of expert segments tau (B, H, 10)."""
        residual = tau - interpolation_prior(tcp_pose, g, self.horizon)
        path = fm.sample_path(residual.flatten(1), noise_std=self.noise_std)
        v = self.velocity(path.x_t, path.t, torch.cat([s, g], dim=-1))
        loss = fm.flow_matching_loss(v, path, data_space=True)
        return loss, {"fm_loss": loss.item()}

    def draw_noise(self, s: Tensor) -> Tensor:
        return self.noise_std * torch.randn(s.shape[0], self.horizon * POSE_DIM, device=s.device, dtype=s.dtype)

    def sample(self, s: Tensor, g: Tensor, tcp_pose: Tensor, noise: Tensor | None = None,
               differentiable: bool = False, num_steps: int | None = None) -> Tensor:
        """tau (B, H, 10) for subgoal g from the state s and the current TCP pose (B, 7)."""
        noise = self.draw_noise(s) if noise is None else noise
        cond = torch.cat([s, g], dim=-1)
        residual = fm.integrate(lambda x, t: self.velocity(x, t, cond), noise, num_steps or self.num_flow_steps,
                                differentiable=differentiable)
        return interpolation_prior(tcp_pose, g, self.horizon) + residual.view(-1, self.horizon, POSE_DIM)

    def pullback(self, s: Tensor, g: Tensor, tcp_pose: Tensor, direction_fn,
                 noise: Tensor | None = None, num_steps: int | None = None) -> tuple[Tensor, Tensor]:
        """v_g = J^T v~(tau) with J = d tau / d g at (s, g): one VJP through the differentiable sampler.

        `direction_fn(tau) -> v~` gives the trajectory-space direction at the generated segment (the
        Teacher's v~_T). Returns (v_g (B, 10), tau (B, H, 10)). The noise is drawn once, so tau(g) is a
        deterministic function of g for this call. `num_steps` (default: the sampler's) is the length of
        the differentiated unroll: with the data-predicting flow, 1 step is the Muscle's prediction of
        the segment from the noise, a cheaper Jacobian of nearly the same map.
        """
        noise = self.draw_noise(s) if noise is None else noise
        g = g.detach().requires_grad_(True)
        with torch.enable_grad():
            tau = self.sample(s.detach(), g, tcp_pose, noise=noise, differentiable=True, num_steps=num_steps)
            v_tau = direction_fn(tau.detach()).detach()
            (v_g,) = torch.autograd.grad(tau, g, grad_outputs=v_tau.reshape(tau.shape))
        return v_g, tau.detach()
