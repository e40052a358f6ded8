"""The Teacher signal the Learner's objective reads: R_T(s, tau) and the direction v~_T(s, tau).

Three implementations, chosen by name (`--teacher` in the game; offline is always "learned"):
  learned  the inverse reward field (reward_field.Teacher): R_T = lambda_EBM R_EBM + lambda_FM R_FM
  oracle   the scripted expert's own segment tau_E(s) from each state (A4, teacher/oracle.py)
  none     no Teacher (A1, A9, A10): R_T = 0 and no direction, so beta_t R_T = 0 whatever beta_t is
The objective never asks which one it holds.
"""

from __future__ import annotations

from typing import Protocol

import torch
from torch import Tensor

from lerobot_magic.teacher.oracle import oracle_direction, oracle_reward


class TeacherSignal(Protocol):
    def reward(self, teacher_obs: Tensor, tau: Tensor, tau_expert: Tensor | None) -> Tensor:
        """(B,) R_T of the segments tau (B, H, 10) at the states teacher_obs (B, D)."""

    def direction(self, teacher_obs: Tensor, tau: Tensor, tau_expert: Tensor | None) -> Tensor:
        """(B, H, 10) v~_T: where the Teacher would move each segment."""


class LearnedTeacher:
    def __init__(self, teacher):
        self.teacher = teacher

    def reward(self, teacher_obs, tau, tau_expert=None):
        return self.teacher.reward(teacher_obs, tau)

    def direction(self, teacher_obs, tau, tau_expert=None):
        return self.teacher.direction(teacher_obs, tau)


class OracleTeacher:
    def __init__(self, reward_clip: float):
        self.reward_clip = reward_clip

    @staticmethod
    def _expert(tau_expert):
        if tau_expert is None:
            raise ValueError("the oracle Teacher needs the expert's segment from each state (tau_expert); "
                             "this batch has none")
        return tau_expert

    def reward(self, teacher_obs, tau, tau_expert=None):
        return oracle_reward(tau, self._expert(tau_expert), self.reward_clip)

    def direction(self, teacher_obs, tau, tau_expert=None):
        return oracle_direction(tau, self._expert(tau_expert))


class NoTeacher:
    def reward(self, teacher_obs, tau, tau_expert=None):
        return torch.zeros(tau.shape[0], dtype=tau.dtype, device=tau.device)

    def direction(self, teacher_obs, tau, tau_expert=None):
        return torch.zeros_like(tau)


TEACHER_SIGNALS = ("learned", "oracle", "none")


def teacher_signal(kind: str, policy) -> TeacherSignal:
    """The signal named `kind` for a MagicPolicy (its learned Teacher and R_max)."""
    if kind == "learned":
        return LearnedTeacher(policy.teacher)
    if kind == "oracle":
        return OracleTeacher(policy.config.reward_clip)
    if kind == "none":
        return NoTeacher()
    raise ValueError(f"unknown Teacher signal {kind!r}; choose one of {TEACHER_SIGNALS}")
