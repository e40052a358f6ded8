"""Coupling beta_t in [0, 1]: how much the Learner trusts the Teacher at this state.

Every coupling is a pure function of per-sample tensors, so it can be tested on hand-built vectors:
  agreement (MAGIC, Eq. 2)  beta = max(0, cos(grad_g Q_task, v_T) - m) / (1 - m),  v_T = J^T v~_T,
                           m = `margin` (0: Eq. 2 as printed; the default 1/sqrt(d) is the spread of a random
                           cosine in the d-D part of the tangent read, 1/sqrt(7) for all of it: unrelated directions
                           then give beta 0.052 on average, not 0.156)
  threshold (A5)           beta = 1[R_T > threshold]
  advantage (A6)           beta = sigmoid((Q_task(s, g + eps v_T/|v_T|) - Q_task(s, g)) / temperature)
  outcome                  beta = P(p_steered > p_plain): the game's per-episode A/B (`OutcomeTrial`) of acting with
                           the subgoal stepped along v_T against acting without; the same beta for every row, and
                           no critic read at all (beta_0 until the game has measured an episode); sceptical:
                           beta = max(0, 2 P - 1), zero while the arms are even, so the Teacher earns its trust
  fixed                    beta = beta_fixed
  none (A1)                beta = 0
During warm-up (the first N_warm Learner updates) every coupling returns beta_0: the critic is not yet
informative enough to reject the Teacher.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import torch
from torch import Tensor, nn


@dataclass
class CouplingInputs:
    """What a coupling may look at, per sample (B, ...). Fields a coupling does not need may be None."""

    grad_q_task: Tensor | None = None  # (B, 10) grad_g Q_task(s, g)
    teacher_direction: Tensor | None = None  # (B, 10) v_T = J^T v~_T in subgoal space
    teacher_reward: Tensor | None = None  # (B,) R_T(s, tau)
    q_task: Callable[[Tensor], Tensor] | None = None  # g -> Q_task(s, g) (B,), for the advantage coupling
    subgoal: Tensor | None = None  # (B, 10) g
    outcome_beta: float | None = None  # the game's OutcomeTrial.beta() (None: no episode measured yet)


def _need(x, name: str, coupling: str):
    if x is None:
        raise ValueError(f"coupling {coupling!r} needs {name}")
    return x


def agreement(inputs: CouplingInputs, margin: float = 0.0, **_) -> Tensor:
    grad_q = _need(inputs.grad_q_task, "grad_q_task", "agreement")
    v_t = _need(inputs.teacher_direction, "teacher_direction", "agreement")
    cos = nn.functional.cosine_similarity(grad_q, v_t, dim=-1, eps=1e-8)
    return ((cos - margin) / (1.0 - margin)).clamp_min(0.0)


def threshold(inputs: CouplingInputs, threshold: float = 0.0, **_) -> Tensor:
    r = _need(inputs.teacher_reward, "teacher_reward", "threshold")
    return (r > threshold).to(r.dtype)


def advantage(inputs: CouplingInputs, step_size: float = 0.1, temperature: float = 0.1, **_) -> Tensor:
    q = _need(inputs.q_task, "q_task", "advantage")
    g = _need(inputs.subgoal, "subgoal", "advantage")
    v_t = _need(inputs.teacher_direction, "teacher_direction", "advantage")
    step = step_size * v_t / v_t.norm(dim=-1, keepdim=True).clamp_min(1e-8)
    return torch.sigmoid((q(g + step) - q(g)) / temperature)


def outcome(inputs: CouplingInputs, beta_0: float = 0.5, sceptical: bool = False, **_) -> Tensor:
    if inputs.outcome_beta is None:
        return fixed(inputs, beta_fixed=beta_0)
    p = inputs.outcome_beta  # P(p_steered > p_plain)
    return fixed(inputs, beta_fixed=max(0.0, 2.0 * p - 1.0) if sceptical else p)


def fixed(inputs: CouplingInputs, beta_fixed: float = 1.0, **_) -> Tensor:
    like = next(x for x in (inputs.teacher_reward, inputs.grad_q_task, inputs.subgoal) if x is not None)
    return torch.full((like.shape[0],), beta_fixed, dtype=like.dtype, device=like.device)


def none(inputs: CouplingInputs, **_) -> Tensor:
    return fixed(inputs, beta_fixed=0.0)


COUPLINGS: dict[str, Callable[..., Tensor]] = {
    "agreement": agreement,
    "threshold": threshold,
    "advantage": advantage,
    "outcome": outcome,
    "fixed": fixed,
    "none": none,
}


def coupling_beta(kind: str, inputs: CouplingInputs, step: int, warmup_steps: int, beta_0: float,
                  **params) -> Tensor:
    """beta_t per sample (B,), detached: beta weighs the Teacher's reward, it is not optimised."""
    if kind not in COUPLINGS:
        raise ValueError(f"unknown coupling {kind!r}; choose one of {sorted(COUPLINGS)}")
    if step < warmup_steps and kind != "none":
        return fixed(inputs, beta_fixed=beta_0).detach()
    return COUPLINGS[kind](inputs, beta_0=beta_0, **params).detach()


def probability_greater(successes_a: int, episodes_a: int, successes_b: int, episodes_b: int,
                        grid: int = 4000) -> float:
    """P(p_a > p_b) for success rates with uniform priors, i.e. p ~ Beta(1 + successes, 1 + failures):
    the integral of pdf_a(x) CDF_b(x) dx, by the midpoint rule on `grid` cells (deterministic, 1e-4 exact)."""
    for s, n, name in ((successes_a, episodes_a, "a"), (successes_b, episodes_b, "b")):
        if not 0 <= s <= n:
            raise ValueError(f"arm {name}: successes must lie in [0, episodes]; got {s} of {n}")
    x = (torch.arange(grid, dtype=torch.float64) + 0.5) / grid

    def pdf(s: int, n: int) -> Tensor:
        a, b = 1 + s, 1 + n - s
        log_norm = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b)
        return torch.exp(log_norm + (a - 1) * torch.log(x) + (b - 1) * torch.log1p(-x)) / grid

    pdf_a, pdf_b = pdf(successes_a, episodes_a), pdf(successes_b, episodes_b)
    cdf_b = torch.cumsum(pdf_b, 0) - pdf_b / 2  # the CDF at each cell's midpoint
    return float((pdf_a * cdf_b).sum().clamp(0.0, 1.0))


@dataclass
class OutcomeTrial:
    """The outcome coupling's evidence: a per-episode A/B of following the Teacher. Each sub-env's episodes are
    either acted with the subgoal stepped along the Teacher's pulled-back direction ("steered") or as the Learner
    would ("plain"), alternately or by Thompson sampling (`draw_steered`); beta is the posterior probability that
    the steered episodes succeed more often. Unlike Eq. 2 it reads no critic: it asks the environment whether the
    Teacher's direction helps."""

    successes: list[int] = field(default_factory=lambda: [0, 0])  # [plain, steered]
    episodes: list[int] = field(default_factory=lambda: [0, 0])

    def record(self, steered: bool, success: bool) -> None:
        self.episodes[int(steered)] += 1
        self.successes[int(steered)] += int(success)

    def beta(self) -> float | None:
        """P(p_steered > p_plain); None before either arm has finished an episode (the coupling then uses beta_0)."""
        if min(self.episodes) == 0:
            return None
        return probability_greater(self.successes[1], self.episodes[1], self.successes[0], self.episodes[0])

    def draw_steered(self, rng: np.random.Generator) -> bool:
        """Thompson sampling: one draw from each arm's posterior Beta(1 + successes, 1 + failures), steer if the
        steered arm's is higher. So the next episode is steered with probability P(p_steered > p_plain), the
        posterior beta() reads: a Teacher the trial finds worse is followed in ever fewer episodes."""
        p_plain, p_steered = (rng.beta(1 + s, 1 + n - s) for s, n in zip(self.successes, self.episodes))
        return bool(p_steered > p_plain)

    def state_dict(self) -> dict:
        return {"successes": list(self.successes), "episodes": list(self.episodes)}

    def load_state_dict(self, state: dict) -> None:
        self.successes, self.episodes = list(state["successes"]), list(state["episodes"])
