"""The Teacher: an inverse reward field over (state, segment), R_T = l_EBM R_EBM + l_FM R_FM clipped to
[-R_max, R_max], with the FM head's velocity as the directional signal v~_T.

The Teacher reads low-dimensional observations through its own encoder (it is a separate player of
the game, not a head on the Learner's Eye), so the Learner's updates never move the reward it is
scored by.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from lerobot_magic.nn import mlp
from lerobot_magic.segments import POSE_DIM
from lerobot_magic.teacher.ebm import EnergyHead, infonce_loss
from lerobot_magic.teacher.fm_head import FlowHead
from lerobot_magic.teacher.negatives import NEGATIVE_NAMES, naive_negatives, structured_negatives


@dataclass
class TeacherWeights:
    lambda_ebm: float = 1.0
    lambda_fm: float = 1.0
    reward_clip: float = 5.0  # R_max
    negatives: str = "structured"  # "structured" (K=4 kinds) or "naive" (A7)
    temperature: float = 0.1  # InfoNCE temperature; R_EBM = -E / temperature
    energy_reg: float = 1.0  # weight of mean(E^2): InfoNCE ignores a common shift of E, this pins E near 0
    direction_time: float = 0.3  # the FM head's path time at which its velocity is the direction v~_T


class Teacher(nn.Module):
    def __init__(self, obs_dim: int, horizon: int, hidden_dim: int, state_dim: int, position_scale: float,
                 weights: TeacherWeights, num_layers: int = 3):
        super().__init__()
        if weights.negatives not in ("structured", "naive"):
            raise ValueError(f"teacher negatives must be 'structured' or 'naive'; got {weights.negatives!r}")
        if weights.lambda_ebm < 0 or weights.lambda_fm < 0 or weights.lambda_ebm + weights.lambda_fm == 0:
            raise ValueError(f"the Teacher needs lambda_ebm, lambda_fm >= 0, not both 0; got "
                             f"lambda_ebm={weights.lambda_ebm}, lambda_fm={weights.lambda_fm}")
        self.weights = weights
        self.position_scale = position_scale
        segment_dim = horizon * POSE_DIM
        self.encoder = mlp(obs_dim, hidden_dim, state_dim, num_layers=2, layer_norm=True)
        self.ebm = EnergyHead(state_dim, segment_dim, hidden_dim, num_layers)
        self.fm = FlowHead(state_dim, segment_dim, hidden_dim, num_layers)

    def loss(self, obs: Tensor, tau: Tensor, tau_shifted: Tensor) -> tuple[Tensor, dict]:
        """InfoNCE on the EBM head + flow matching on the FM head, both on expert segments."""
        return self.loss_from_features(self.encoder(obs), tau, tau_shifted)

    def loss_from_features(self, s: Tensor, tau: Tensor, tau_shifted: Tensor,
                           extra_negatives: Tensor | None = None) -> tuple[Tensor, dict]:
        """`loss` for an already encoded state s = encoder(obs), so a caller that also needs R_T encodes once.

        `extra_negatives` (B, L, H, 10) join the K structured (or naive) ones: in the online game these
        are the Learner's own segments from the expert's states, the adversarial half of the game.
        A head whose weight is 0 (ablations A2, A3) is not trained.
        """
        w = self.weights
        loss, info = tau.new_zeros(()), {}
        if w.lambda_ebm > 0:
            if w.negatives == "structured":
                negatives = structured_negatives(tau, tau_shifted, self.position_scale)
            else:
                negatives = naive_negatives(tau)
            names = list(NEGATIVE_NAMES[w.negatives])
            if extra_negatives is not None:
                negatives = torch.cat([negatives, extra_negatives], dim=1)
                names += [f"learner{k}" if extra_negatives.shape[1] > 1 else "learner"
                          for k in range(extra_negatives.shape[1])]
            # One EBM pass over the positive and its negatives: the spectral norm's power iteration and
            # weight division run once per loss, not once per call.
            energies = self.ebm(s, torch.cat([tau[:, None], negatives], dim=1))
            energy_pos, energy_neg = energies[:, 0], energies[:, 1:]
            # Where the expert holds still (an episode's last frames) the time-shifted segment is the
            # positive itself: no negative, so it leaves the softmax instead of pulling E_pos up.
            valid = torch.ones_like(energy_neg, dtype=torch.bool)
            if w.negatives == "structured":
                valid[:, 0] = (negatives[:, 0] - tau).abs().flatten(1).amax(1) > 1e-4
            nce, nce_info = infonce_loss(energy_pos, energy_neg, w.temperature, valid)
            # Without this the energies drift together and R_EBM walks into the clip (seen in training).
            energy_reg = w.energy_reg * (energy_pos.pow(2).mean() + energy_neg.pow(2).mean())
            loss = loss + nce + energy_reg
            info.update(nce_info, energy_reg=energy_reg.item())
            with torch.no_grad():  # how far R_EBM separates experts from each negative kind (free: energies exist)
                margin = (energy_neg - energy_pos[:, None]) / w.temperature
                info["ebm_margin"] = margin[valid].mean().item()
                for k, name in enumerate(names):
                    kept = valid[:, k]
                    info[f"ebm_margin_{name}"] = margin[kept, k].mean().item() if kept.any() else 0.0
        if w.lambda_fm > 0:
            fm_loss, fm_info = self.fm.loss(s, tau)
            loss = loss + fm_loss
            info.update(fm_info)
        return loss, info

    def reward_from_features(self, s: Tensor, tau: Tensor) -> Tensor:
        w = self.weights
        r = tau.new_zeros(tau.shape[0])
        if w.lambda_ebm > 0:
            r = r + w.lambda_ebm * -self.ebm(s, tau) / w.temperature
        if w.lambda_fm > 0:
            r = r + w.lambda_fm * self.fm.reward(s, tau)
        return r.clamp(-w.reward_clip, w.reward_clip)

    def reward(self, obs: Tensor, tau: Tensor) -> Tensor:
        """R_T(s, tau) (B,), clipped to [-R_max, R_max]."""
        return self.reward_from_features(self.encoder(obs), tau)

    def direction(self, obs: Tensor, tau: Tensor) -> Tensor:
        """v~_T(s, tau) (B, H, 10): the FM head's velocity; with the FM head switched off (EBM-only,
        ablation A2) the steepest descent of the energy, -grad_tau E, plays that role."""
        s = self.encoder(obs)
        if self.weights.lambda_fm > 0:
            return self.fm.direction(s, tau, self.weights.direction_time)
        tau = tau.detach().requires_grad_(True)
        with torch.enable_grad():
            (grad,) = torch.autograd.grad(self.ebm(s, tau).sum(), tau)
        return -grad
