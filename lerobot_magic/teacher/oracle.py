"""Oracle Teacher (ablation A4): reward and direction from the scripted expert's own segment tau_E(s).

    R_T^oracle(s, tau) = -clip(rms(tau - tau_E(s)), 0, R_max)      v~_T(s, tau) = tau_E(s) - tau

tau_E(s) is simulated from the state itself (`SegmentEnv.expert_lookahead`) and stored with the
transition; for demos it is the demo's segment. It is the best Teacher the coupling could be
offered, so A0 vs A4 measures what learning the reward field costs (DESIGN.md).
"""

from __future__ import annotations

from torch import Tensor


def oracle_reward(tau: Tensor, tau_expert: Tensor, reward_clip: float) -> Tensor:
    """(B, H, 10) x 2 -> (B,): minus the RMS distance per pose, in segment units, clipped to R_max."""
    return -(tau - tau_expert).pow(2).mean((-1, -2)).sqrt().clamp(max=reward_clip)


def oracle_direction(tau: Tensor, tau_expert: Tensor) -> Tensor:
    return tau_expert - tau
