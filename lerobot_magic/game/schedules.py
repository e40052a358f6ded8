"""Robbins-Monro step sizes for the two players (Proposition 1).

alpha_n = alpha_0 / (1 + n / n_0)^kappa with 1/2 < kappa <= 1 satisfies sum alpha_n = inf and
sum alpha_n^2 < inf (Robbins & Monro 1951). With kappa_L > kappa_T the ratio
alpha^L_n / alpha^T_n = (alpha^L_0 / alpha^T_0) (1 + n / n_0)^(kappa_T - kappa_L) -> 0: the Learner is
the slow iterate and the Teacher the fast one (Borkar 2008, Ch. 6), see DESIGN.md "Timescales".
`n_0` keeps the rates near alpha_0 for the first n_0 updates, so short runs are not starved.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class RobbinsMonro:
    kappa: float  # decay exponent, in (1/2, 1]
    n_0: float = 5000.0  # updates before the decay is felt

    def __post_init__(self):
        if not 0.5 < self.kappa <= 1.0:
            raise ValueError(f"Robbins-Monro needs 1/2 < kappa <= 1 (sum alpha = inf, sum alpha^2 < inf); "
                             f"got kappa={self.kappa}")
        if self.n_0 <= 0:
            raise ValueError(f"n_0 must be > 0; got {self.n_0}")

    def factor(self, n: int) -> float:
        """alpha_n / alpha_0 after n updates."""
        return (1.0 + n / self.n_0) ** -self.kappa

    def scheduler(self, optimizer: torch.optim.Optimizer) -> torch.optim.lr_scheduler.LambdaLR:
        return torch.optim.lr_scheduler.LambdaLR(optimizer, self.factor)


def check_two_timescales(learner: RobbinsMonro, teacher: RobbinsMonro) -> None:
    """Proposition 1 needs alpha^L_n / alpha^T_n -> 0, i.e. the Learner's rate decays faster."""
    if learner.kappa <= teacher.kappa:
        raise ValueError(
            f"two-timescale condition alpha^L/alpha^T -> 0 needs learner_kappa > teacher_kappa; got "
            f"learner_kappa={learner.kappa}, teacher_kappa={teacher.kappa}"
        )


def step_size_ratio(learner: RobbinsMonro, teacher: RobbinsMonro, lr_learner: float, lr_teacher: float, n: int) -> float:
    return lr_learner * learner.factor(n) / (lr_teacher * teacher.factor(n))
