"""Brain (pi_theta): a flow-matching policy over the 10-D subgoal g = (xyz, 6-D rotation, gripper).

Training is importance-weighted flow matching (our reading of the "importance-sampling flow-matching
actor-critic" the paper cites; see DESIGN.md): the entropy-regularised optimal policy is
pi*(g|s) ~ pi_ref(g|s) exp(Q(s, g) / alpha), so flow matching on reference samples g_i weighted by
w_i = softmax_i(Q(s, g_i) / alpha) fits pi*. Offline, with no trusted critic, weights are uniform:
plain flow-matching behaviour cloning on the demos' subgoals.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from lerobot_magic import flow_matching as fm
from lerobot_magic.segments import SUBGOAL_DIM


class Brain(nn.Module):
    def __init__(self, state_dim: int, hidden_dim: int, num_layers: int = 3, num_flow_steps: int = 10,
                 prediction: str = "velocity"):
        super().__init__()
        self.num_flow_steps = num_flow_steps
        self.velocity = fm.MLPVelocity(SUBGOAL_DIM, state_dim, hidden_dim, num_layers, prediction=prediction)

    def loss(self, s: Tensor, g: Tensor, weights: Tensor | None = None) -> tuple[Tensor, dict]:
        path = fm.sample_path(g)
        v = self.velocity(path.x_t, path.t, s)
        loss = fm.flow_matching_loss(v, path, weights, data_space=self.velocity.prediction == "data")
        return loss, {"fm_loss": loss.item()}

    def sample(self, s: Tensor, noise: Tensor | None = None) -> Tensor:
        if noise is None:
            noise = torch.randn(s.shape[0], SUBGOAL_DIM, device=s.device, dtype=s.dtype)
        return fm.integrate(lambda x, t: self.velocity(x, t, s), noise, self.num_flow_steps)


def importance_weights(q_values: Tensor, alpha: float) -> Tensor:
    """Self-normalised weights exp(Q/alpha) over the candidate axis (last), times the count so a
    uniform Q gives weight 1. alpha > 0 is the entropy temperature of Proposition 1."""
    if alpha <= 0:
        raise ValueError(f"alpha must be > 0 (entropy regularisation); got {alpha}")
    return torch.softmax(q_values / alpha, dim=-1) * q_values.shape[-1]
