"""FM head of the Teacher: a conditional flow v_Theta(x_t, t | s) over expert segments.

- Training: conditional flow matching on expert segments (time convention of flow_matching.py).
- Scalar reward R_FM(s, tau): the mean cosine between the predicted velocity and the straight-path
  target tau - x_0 at a few fixed (x_0, t) probes. An expert-like tau is a point the flow was trained
  to reach, so its velocities point at it (cos -> 1); an off-distribution tau gets cos near 0 or below.
  Probes use a fixed seed so the reward is a deterministic function of (s, tau).
- Directional signal v~_T(s, tau) = v_Theta(tau, t_dir | s): evaluated at the candidate itself,
  v = (E[x_1 | x_t = tau] - tau) / (1 - t), i.e. it points from tau towards the expert segments the
  Teacher expects from s. Late times (0.9) are sharp near the demos; earlier ones were trained on
  noisier x_t and so extrapolate better to the Learner's off-demo segments (MagicConfig.teacher_direction_time).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from lerobot_magic import flow_matching as fm


class FlowHead(nn.Module):
    def __init__(self, state_dim: int, segment_dim: int, hidden_dim: int, num_layers: int = 3,
                 probe_times: tuple[float, ...] = (0.25, 0.5, 0.75), probe_seed: int = 0):
        super().__init__()
        self.segment_dim = segment_dim
        self.velocity = fm.MLPVelocity(segment_dim, state_dim, hidden_dim, num_layers)
        self.probe_times = probe_times
        self.probe_seed = probe_seed

    def loss(self, s: Tensor, tau: Tensor) -> tuple[Tensor, dict]:
        path = fm.sample_path(tau.flatten(1))
        loss = fm.flow_matching_loss(self.velocity(path.x_t, path.t, s), path)
        return loss, {"fm_loss": loss.item()}

    def _probe_noise(self, like: Tensor) -> Tensor:
        gen = torch.Generator(device="cpu").manual_seed(self.probe_seed)
        n = torch.randn(len(self.probe_times), self.segment_dim, generator=gen)
        return n.to(device=like.device, dtype=like.dtype)

    def reward(self, s: Tensor, tau: Tensor) -> Tensor:
        """s (B, S), tau (B, H, 10) -> R_FM in [-1, 1], shape (B,)."""
        x_1 = tau.flatten(1)
        B, P = x_1.shape[0], len(self.probe_times)
        # all probes in one pass of the network: rows ordered probe-major, (P * B, D)
        t = torch.tensor(self.probe_times, device=x_1.device, dtype=x_1.dtype).repeat_interleave(B)
        x_0 = self._probe_noise(x_1).repeat_interleave(B, dim=0)
        path = fm.sample_path(x_1.repeat(P, 1), t=t, x_0=x_0)
        v = self.velocity(path.x_t, t, s.repeat(P, 1))
        return nn.functional.cosine_similarity(v, path.dx_t, dim=-1).view(P, B).mean(0)

    def direction(self, s: Tensor, tau: Tensor, time: float) -> Tensor:
        """v~_T (B, H, 10): where the Teacher would move this segment, read at path time `time`
        (the Teacher's `TeacherWeights.direction_time`)."""
        x = tau.flatten(1)
        t = torch.full((x.shape[0],), time, device=x.device, dtype=x.dtype)
        return self.velocity(x, t, s).view_as(tau)
