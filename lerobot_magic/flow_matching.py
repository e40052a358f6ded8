"""Conditional flow matching: probability path, velocity model wrapper and ODE solver.

Time convention, used by every flow in this project (Brain, Muscle, Teacher FM head):
    t = 0 is noise x_0 ~ N(0, I), t = 1 is data x_1.
The path is the straight (rectified / optimal-transport) one of Lipman et al. (2022) with sigma_min = 0:
    x_t = (1 - t) x_0 + t x_1,   target velocity  u_t = dx_t/dt = x_1 - x_0.
Sampling integrates dx/dt = v(x, t | c) from t = 0 to t = 1. (LeRobot's pi0/smolvla helpers run the
other way; nothing here shares code with them, so the two cannot get mixed up.)

The path, the loss and the solver live together so the training target and the sampler cannot drift
apart.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import torch
from torch import Tensor, nn

VelocityFn = Callable[[Tensor, Tensor], Tensor]  # (x_t, t) -> v, with any condition bound in


@dataclass
class PathSample:
    x_0: Tensor  # noise
    x_1: Tensor  # data
    t: Tensor  # (batch,)
    x_t: Tensor
    dx_t: Tensor  # target velocity x_1 - x_0


def sample_path(x_1: Tensor, t: Tensor | None = None, x_0: Tensor | None = None, noise_std: float = 1.0) -> PathSample:
    """Draw a point of the straight path for each data sample in `x_1` (batch first).

    `noise_std` scales the source N(0, noise_std^2 I); samplers must draw x_0 with the same scale.
    """
    batch = x_1.shape[0]
    if t is None:
        t = torch.rand(batch, device=x_1.device, dtype=x_1.dtype)
    if t.shape != (batch,):
        raise ValueError(f"t must have shape [batch]=({batch},); got {tuple(t.shape)}")
    if x_0 is None:
        x_0 = noise_std * torch.randn_like(x_1)
    t_ = t.reshape(batch, *([1] * (x_1.ndim - 1)))
    x_t = (1 - t_) * x_0 + t_ * x_1
    return PathSample(x_0=x_0, x_1=x_1, t=t, x_t=x_t, dx_t=x_1 - x_0)


def flow_matching_loss(v_pred: Tensor, path: PathSample, weights: Tensor | None = None,
                       data_space: bool = False) -> Tensor:
    """Per-sample squared error to the target velocity, optionally importance-weighted, then mean.

    data_space=True weighs each sample by (1 - t)^2, which turns |v - u|^2 into |x_1_hat - x_1|^2 for a
    data-predicting model (see MLPVelocity): the same objective, without the 1/(1-t)^2 blow-up near t=1.
    """
    per_sample = (v_pred - path.dx_t).pow(2).flatten(1).mean(1)
    if data_space:
        per_sample = per_sample * (1 - path.t).pow(2)
    if weights is None:
        return per_sample.mean()
    if weights.shape != per_sample.shape:
        raise ValueError(f"weights must have shape {tuple(per_sample.shape)}; got {tuple(weights.shape)}")
    return (weights * per_sample).sum() / weights.sum().clamp_min(1e-8)


class TimeEmbedding(nn.Module):
    """Sinusoidal features of t in [0, 1], so small velocity MLPs can resolve where on the path they are."""

    def __init__(self, dim: int = 32, max_period: float = 100.0):
        super().__init__()
        if dim % 2:
            raise ValueError(f"TimeEmbedding dim must be even; got {dim}")
        freqs = torch.exp(-torch.log(torch.tensor(max_period)) * torch.arange(dim // 2) / (dim // 2))
        self.register_buffer("freqs", freqs * 2 * torch.pi, persistent=False)

    def forward(self, t: Tensor) -> Tensor:
        angles = t[:, None] * self.freqs[None]
        return torch.cat([angles.sin(), angles.cos()], dim=-1)


class MLPVelocity(nn.Module):
    """v(x_t, t | c) for flattened x: an MLP over [x_t, time features, condition].

    prediction="velocity": the MLP outputs v directly.
    prediction="data": the MLP outputs x_1_hat and v = (x_1_hat - x_t) / (1 - t), the velocity of the
    straight path through x_t that ends at x_1_hat. Same flow, but the network need not carry x_t
    through to its output, which a plain MLP learns slowly in high dimension (the Muscle's 160-D
    segments); train it with flow_matching_loss(..., data_space=True).
    """

    def __init__(self, x_dim: int, cond_dim: int, hidden_dim: int, num_layers: int = 3, time_dim: int = 32,
                 prediction: str = "velocity"):
        super().__init__()
        if prediction not in ("velocity", "data"):
            raise ValueError(f"prediction must be 'velocity' or 'data'; got {prediction!r}")
        self.prediction = prediction
        self.x_dim = x_dim
        self.time = TimeEmbedding(time_dim)
        layers: list[nn.Module] = []
        d = x_dim + time_dim + cond_dim
        for _ in range(num_layers):
            layers += [nn.Linear(d, hidden_dim), nn.SiLU()]
            d = hidden_dim
        layers.append(nn.Linear(d, x_dim))
        self.net = nn.Sequential(*layers)

    def forward(self, x_t: Tensor, t: Tensor, cond: Tensor) -> Tensor:
        if x_t.shape[-1] != self.x_dim:
            raise ValueError(f"x_t must have last dim {self.x_dim}; got {tuple(x_t.shape)}")
        out = self.net(torch.cat([x_t, self.time(t), cond], dim=-1))
        if self.prediction == "data":
            return (out - x_t) / (1 - t[:, None]).clamp_min(1e-3)
        return out


def integrate(
    velocity: VelocityFn,
    x_0: Tensor,
    num_steps: int,
    method: str = "euler",
    t_start: float = 0.0,
    t_end: float = 1.0,
    differentiable: bool = False,
) -> Tensor:
    """Integrate dx/dt = velocity(x, t) with a fixed step, batch first.

    differentiable=False runs under no_grad (fast sampling). differentiable=True keeps the whole
    trajectory in the autograd graph, so anything the velocity closes over (e.g. the Muscle's subgoal
    g) gets gradients through every step: this is what makes J = d tau / d g one VJP.
    """
    if num_steps < 1:
        raise ValueError(f"num_steps must be >= 1; got {num_steps}")
    if method not in ("euler", "midpoint"):
        raise ValueError(f"method must be 'euler' or 'midpoint'; got {method!r}")
    dt = (t_end - t_start) / num_steps
    with torch.set_grad_enabled(differentiable):
        x = x_0
        for i in range(num_steps):
            t = torch.full((x.shape[0],), t_start + i * dt, device=x.device, dtype=x.dtype)
            if method == "euler":
                x = x + dt * velocity(x, t)
            else:
                x_mid = x + 0.5 * dt * velocity(x, t)
                x = x + dt * velocity(x_mid, t + 0.5 * dt)
    return x
