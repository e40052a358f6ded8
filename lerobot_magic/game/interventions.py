"""When the scripted expert is asked, per sub-env and segment (`--queries`):

  none     never.
  random   it takes over a segment with probability `query_probability` (a stand-in for a human who
           grabs the leader arm now and then; on a robot this is a LeRobot teleoperator).
  thrifty  ThriftyDAgger (Hoque et al. 2021): it takes over when the state is *novel* (the Brain's
           subgoal samples spread more than on `thrifty_novelty_quantile` of the demo states) or
           *risky* (1 - Q_task, the critic's success estimate under the sparse reward, exceeds
           `thrifty_risk_threshold`).
  dagger   DAgger (Ross et al. 2011): the Learner keeps executing; the expert labels every visited
           state with its own segment (simulated from that state and undone), aggregated into D_E.
Takeovers and labels are flagged `intervention` in the replay, join D_E, and are counted; all of them
stop at `query_budget`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass
class QueryCounter:
    budget: int  # -1 = unlimited
    used: int = 0
    takeovers: int = 0
    labels: int = 0
    novel: int = 0  # thrifty: takeovers triggered by novelty
    risky: int = 0  # thrifty: takeovers triggered by risk

    def allow(self, wanted: np.ndarray) -> np.ndarray:
        """Grant queries in order until the budget runs out."""
        if self.budget < 0:
            granted = wanted.copy()
        else:
            granted = wanted & (np.cumsum(wanted) <= self.budget - self.used)
        self.used += int(granted.sum())
        return granted


class QueryGate:
    def __init__(self, mode: str, counter: QueryCounter, rng: np.random.Generator, probability: float = 0.1,
                 novelty_threshold: float | None = None, risk_threshold: float = 0.5):
        self.mode, self.counter, self.rng = mode, counter, rng
        self.probability, self.novelty_threshold, self.risk_threshold = probability, novelty_threshold, risk_threshold

    @property
    def needs_expert(self) -> bool:
        return self.mode != "none"

    def takeover(self, n: int, novelty: torch.Tensor | None = None, success: torch.Tensor | None = None) -> np.ndarray:
        """(n,) bool: which sub-envs the expert drives this segment."""
        if self.mode == "random":
            return self.counter_takeovers(self.rng.random(n) < self.probability)
        if self.mode == "thrifty":
            novel = (novelty > self.novelty_threshold).cpu().numpy()
            risky = ((1.0 - success) > self.risk_threshold).cpu().numpy()
            granted = self.counter_takeovers(novel | risky)
            self.counter.novel += int((granted & novel).sum())
            self.counter.risky += int((granted & risky & ~novel).sum())
            return granted
        return np.zeros(n, dtype=bool)

    def counter_takeovers(self, wanted: np.ndarray) -> np.ndarray:
        granted = self.counter.allow(wanted)
        self.counter.takeovers += int(granted.sum())
        return granted

    def label(self, n: int) -> np.ndarray:
        """(n,) bool: which sub-envs' states the expert labels (DAgger)."""
        if self.mode != "dagger":
            return np.zeros(n, dtype=bool)
        granted = self.counter.allow(np.ones(n, dtype=bool))
        self.counter.labels += int(granted.sum())
        return granted
