"""Brain (pi_theta): a flow-matching policy over the 10-D subgoal g = (xyz, 6-D rotation, gripper).

Training is importance-weighted flow matching (our reading of the "importance-sampling flow-matching
actor-critic" the paper cites; see DESIGN.md): the entropy-regularised optimal policy is
pi*(g|s) ~ pi_ref(g|s) exp(Q(s, g) / alpha), so flow matching on reference samples g_i weighted by
w_i = softmax_i(Q(s, g_i) / alpha) fits pi*. Offline, with no trusted critic, weights are uniform:
plain flow-matching behaviour cloning on the demos' subgoals.

The one-step policy (Park et al. 2025, flow Q-learning): mu(s, z) maps the flow's own source noise z
straight to a subgoal. It is distilled from the flow (same z, the ODE's endpoint as its target), so it
starts as the flow's copy, and online it climbs Q_shaped by its gradient while the distillation keeps
it near the flow, which itself only ever clones D_E. The game acts with it (`brain_actor`); the flow
is never pushed by a critic, so the expert anchor cannot drift.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from lerobot_magic import flow_matching as fm
from lerobot_magic.nn import mlp
from lerobot_magic.segments import SUBGOAL_DIM


class Brain(nn.Module):
    def __init__(self, state_dim: int, hidden_dim: int, num_layers: int = 3, num_flow_steps: int = 10,
                 prediction: str = "velocity"):
        super().__init__()
        self.num_flow_steps = num_flow_steps
        self.velocity = fm.MLPVelocity(SUBGOAL_DIM, state_dim, hidden_dim, num_layers, prediction=prediction)
        self.one_step = mlp(state_dim + SUBGOAL_DIM, hidden_dim, SUBGOAL_DIM, num_layers)

    def loss(self, s: Tensor, g: Tensor, weights: Tensor | None = None) -> tuple[Tensor, dict]:
        path = fm.sample_path(g)
        v = self.velocity(path.x_t, path.t, s)
        loss = fm.flow_matching_loss(v, path, weights, data_space=self.velocity.prediction == "data")
        return loss, {"fm_loss": loss.item()}

    def draw_noise(self, s: Tensor) -> Tensor:
        return torch.randn(s.shape[0], SUBGOAL_DIM, device=s.device, dtype=s.dtype)

    def sample(self, s: Tensor, noise: Tensor | None = None) -> Tensor:
        """A subgoal from the flow: integrate the ODE from `noise` (default: fresh) at t = 0 to t = 1."""
        noise = self.draw_noise(s) if noise is None else noise
        return fm.integrate(lambda x, t: self.velocity(x, t, s), noise, self.num_flow_steps)

    def act(self, s: Tensor, noise: Tensor | None = None) -> Tensor:
        """A subgoal from the one-step policy mu(s, z): one MLP pass, differentiable in its weights."""
        noise = self.draw_noise(s) if noise is None else noise
        return self.one_step(torch.cat([s, noise], dim=-1))

    def distillation_loss(self, s: Tensor, rows: int | None = None) -> tuple[Tensor, Tensor]:
        """(mean |mu(s, z) - flow(s, z)|^2, mu(s, z)) for fresh z: the one-step policy's anchor to the flow.
        The loss reads the first `rows` rows only (None: all; rows are i.i.d.): its target integrates the
        flow's ODE, num_flow_steps passes of the velocity MLP, the costliest term of an offline update.
        mu(s, z) is returned for every row (one pass), for the actor's Q step."""
        noise = self.draw_noise(s)
        n = s.shape[0] if rows is None else min(rows, s.shape[0])
        with torch.no_grad():
            target = self.sample(s[:n], noise[:n])
        g = self.act(s, noise)
        return (g[:n] - target).pow(2).mean(), g


def importance_weights(q_values: Tensor, alpha: float) -> Tensor:
    """Self-normalised weights exp(Q/alpha) over the candidate axis (last), times the count so a
    uniform Q gives weight 1. alpha > 0 is the entropy temperature of Proposition 1."""
    if alpha <= 0:
        raise ValueError(f"alpha must be > 0 (entropy regularisation); got {alpha}")
    return torch.softmax(q_values / alpha, dim=-1) * q_values.shape[-1]
