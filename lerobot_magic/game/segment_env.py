"""The environment side of the game: a ManiSkill env that executes whole segments.

One call of `run_segment` plays H `pd_ee_pose` targets (the Muscle's segment, or the scripted expert
when it takes over an env), stops accumulating for a sub-env once its episode ends, and resets ended
sub-envs with fresh seeds afterwards. `expert_lookahead` asks the scripted expert "what would you do
from here" for a whole segment by simulating it and restoring the sim state (the oracle Teacher A4
and DAgger's labels need that). Everything is batched over the env's sub-scenes, so one code path
serves `physx_cpu` (one env per process) and `physx_cuda` (many).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch

from lerobot_magic.envs.maniskill import ObservationAdapter, make_maniskill_env, state_dense_reward, task_spec
from lerobot_magic.experts.base import make_expert, sim_backend_name

# R_env, per step (REWARD_MODES), with phi = ManiSkill's normalized dense reward of the state (in [0, 1], 1 at
# success; magic-collect records it per frame as next.dense_reward):
#   sparse           1 on the step that reaches success, which ends the episode.
#   normalized_dense ManiSkill's dense reward with the success absorbing: (1 - gamma) phi(s') before success and 1
#                    on the success step, i.e. (1 - gamma) times ManiSkill's reward for holding the success forever
#                    (1 per step). Values stay in [0, 1] as with sparse, and success beats hovering near it, which
#                    the raw reward with termination on success would not (it would pay to never finish).
#   dense_potential  sparse + gamma phi(s') - phi(s), potential-based shaping (Ng et al. 1999): the sparse task's
#                    optimal policies, and over a segment sparse return + gamma^n phi(s_n) - phi(s_0), so the value
#                    of a subgoal depends on where its segment ends from the first update.
REWARD_MODES = ("sparse", "normalized_dense", "dense_potential")


@dataclass
class SegmentResult:
    """What happened while a segment ran, per sub-env (N, ...), numpy."""

    actions: np.ndarray  # (N, H, 7) executed targets; after an episode's end the last one is repeated
    rewards: np.ndarray  # (N, H) per-step R_env, 0 after the end
    success: np.ndarray  # (N, H) bool, per step
    num_steps: np.ndarray  # (N,) steps executed before the episode ended (H if it did not)
    terminated: np.ndarray  # (N,) bool: success or failure ended the episode (no bootstrap)
    truncated: np.ndarray  # (N,) bool: the step budget ran out (bootstrap)
    next_obs: dict[str, np.ndarray]  # observation after the segment (the terminal one for ended envs)
    took_over: np.ndarray  # (N,) bool: the expert executed this segment
    step_obs: dict[str, np.ndarray] | None = None  # (N, H, ...) the observation each executed step acted on
    potential: np.ndarray | None = None  # (N,) phi of the state after the segment (dense modes)

    @property
    def done(self) -> np.ndarray:
        return self.terminated | self.truncated


def dense_step_reward(mode: str, success, potential, next_potential, gamma: float):
    """R_env of one step under a dense mode (REWARD_MODES) from success and phi(s), phi(s'); numpy or torch."""
    if mode == "dense_potential":
        return success * 1.0 + gamma * next_potential - potential
    if mode == "normalized_dense":
        return success * 1.0 + (1 - success * 1.0) * (1 - gamma) * next_potential
    raise ValueError(f"not a dense reward mode: {mode!r}")


def repeat_last_target(executed: np.ndarray, num_steps: np.ndarray) -> None:
    """In place: (N, H, 7) targets past each row's `num_steps` repeat its last executed one (LeRobot pads so too)."""
    for k in range(1, executed.shape[1]):
        pad = num_steps <= k
        executed[pad, k] = executed[pad, k - 1]


class SegmentEnv:
    def __init__(self, task: str, obs_mode: str = "state", num_envs: int = 1, sim_backend: str = "cpu",
                 reward_mode: str = "sparse", max_episode_steps: int | None = None, horizon: int = 16,
                 seed: int = 0, with_expert: bool = False, seed_stride: int = 1, gamma: float = 0.99):
        if reward_mode not in REWARD_MODES:
            raise ValueError(f"reward_mode must be one of {REWARD_MODES}; got {reward_mode!r}")
        self.task, self.num_envs, self.horizon = task, num_envs, horizon
        self.reward_mode, self.gamma = reward_mode, gamma  # gamma: the shaping's discount (the critics' own)
        self.max_episode_steps = max_episode_steps or task_spec(task).max_episode_steps
        self.env = make_maniskill_env(task, obs_mode, num_envs=num_envs, sim_backend=sim_backend_name(sim_backend),
                                      reward_mode="sparse" if reward_mode == "sparse" else "normalized_dense",
                                      max_episode_steps=self.max_episode_steps)
        self.unwrapped = self.env.unwrapped
        self.adapter = ObservationAdapter(self.env, task, obs_mode)
        self.expert = make_expert(task) if with_expert else None
        # Episodes draw seeds seed, seed + stride, ...: worker i of W processes uses seed + i and stride W,
        # so no two episodes of a run share a seed.
        self.next_seed, self.seed_stride = seed, seed_stride
        self.episode_seeds = np.zeros(num_envs, dtype=np.int64)
        self.episode_steps = np.zeros(num_envs, dtype=np.int64)
        self.success_once = np.zeros(num_envs, dtype=bool)
        self.obs: dict[str, np.ndarray] = {}
        self.potential = np.zeros(num_envs, dtype=np.float32)  # phi of the current states (dense modes)
        self.finished_episodes: list[dict] = []  # {seed, success_once, length}, drained by the loop

    # ------------------------------------------------------------------ episodes
    def _draw_seeds(self, n: int) -> list[int]:
        seeds = [self.next_seed + j * self.seed_stride for j in range(n)]
        self.next_seed += n * self.seed_stride
        return seeds

    @property
    def next_seeds(self) -> list[int]:
        return [self.next_seed]

    def _potentials(self, raw, info) -> np.ndarray:
        """(N,) phi: ManiSkill's normalized dense reward of the current states."""
        return state_dense_reward(self.unwrapped, info, raw).cpu().numpy().astype(np.float32)

    def reset(self) -> dict[str, np.ndarray]:
        seeds = self._draw_seeds(self.num_envs)
        raw, info = self.env.reset(seed=seeds if self.num_envs > 1 else seeds[0])
        if self.reward_mode != "sparse":
            self.potential = self._potentials(raw, info)
        self.episode_seeds[:] = seeds
        self.episode_steps[:] = 0
        self.success_once[:] = False
        if self.expert is not None:
            self.expert.reset()
        self.obs = self.adapter(raw)
        return self.obs

    def _reset_ended(self, ended: np.ndarray) -> None:
        idx = np.flatnonzero(ended)
        if len(idx) == 0:
            return
        for i in idx:
            self.finished_episodes.append({"seed": int(self.episode_seeds[i]), "length": int(self.episode_steps[i]),
                                           "success_once": bool(self.success_once[i])})
        if len(idx) == self.num_envs:
            self.reset()
            return
        seeds = self._draw_seeds(len(idx))
        raw, info = self.env.reset(seed=seeds, options={"env_idx": torch.as_tensor(idx, device=self.unwrapped.device)})
        if self.reward_mode != "sparse":
            self.potential[idx] = self._potentials(raw, info)[idx]
        fresh = self.adapter(raw)
        for key in self.obs:
            self.obs[key][idx] = fresh[key][idx]
        self.episode_seeds[idx] = seeds
        self.episode_steps[idx] = 0
        self.success_once[idx] = False
        if self.expert is not None:
            self.expert.reset(torch.as_tensor(ended, device=self.unwrapped.device))

    # ------------------------------------------------------------------ segments
    def _play(self, actions: np.ndarray | None, expert_mask: np.ndarray, expert, max_steps: int | None = None) -> SegmentResult:
        """Step H times (at most `max_steps`); rows in `expert_mask` (or all when `actions` is None) follow `expert`."""
        N, H = self.num_envs, self.horizon
        device = self.unwrapped.device
        executed = np.zeros((N, H, 7), dtype=np.float32)
        rewards = np.zeros((N, H), dtype=np.float32)
        success = np.zeros((N, H), dtype=bool)
        num_steps = np.zeros(N, dtype=np.int64)
        terminated = np.zeros(N, dtype=bool)
        truncated = np.zeros(N, dtype=bool)
        active = np.ones(N, dtype=bool)
        next_obs = None
        step_obs = {key: np.zeros((N, H, *v.shape[1:]), dtype=v.dtype) for key, v in self.obs.items()}
        current = self.obs
        potential = self.potential.copy()  # phi(s_k), dense modes only
        mask_t = torch.as_tensor(expert_mask, device=device)[:, None]
        for k in range(min(H, max_steps or H)):
            if actions is None:
                action = expert.act(self.env)
            else:
                action = torch.as_tensor(actions[:, k], device=device, dtype=torch.float32)
                if expert_mask.any():
                    action = torch.where(mask_t, expert.act(self.env).to(action.dtype), action)
            for key, v in current.items():
                step_obs[key][active, k] = v[active]
            raw, reward, term, trunc, info = self.env.step(action)
            a = action.cpu().numpy()
            executed[active, k] = a[active]
            reward = reward.cpu().numpy().reshape(N).astype(np.float32)
            step_success = info["success"].cpu().numpy().reshape(N).astype(bool)
            if self.reward_mode != "sparse":  # ManiSkill's reward is phi(s_{k+1})
                shaped = dense_step_reward(self.reward_mode, step_success, potential, reward, self.gamma)
                potential = np.where(active, reward, potential)  # an ended episode keeps its last state's phi
                reward = shaped
            rewards[active, k] = reward[active]
            success[active, k] = step_success[active]
            num_steps[active] += 1
            term, trunc = term.cpu().numpy().reshape(N).astype(bool), trunc.cpu().numpy().reshape(N).astype(bool)
            obs = current = self.adapter(raw)
            if next_obs is None:
                next_obs = {key: v.copy() for key, v in obs.items()}
            else:
                for key, v in obs.items():
                    next_obs[key][active] = v[active]
            ended = active & (term | trunc)
            terminated |= ended & term
            truncated |= ended & trunc & ~term
            active &= ~ended
            if not active.any():
                break
        repeat_last_target(executed, num_steps)
        return SegmentResult(executed, rewards, success, num_steps, terminated, truncated, next_obs,
                             took_over=expert_mask.copy() if actions is not None else np.ones(N, dtype=bool),
                             step_obs=step_obs, potential=potential)

    def run_segment(self, actions: np.ndarray, takeover: np.ndarray | None = None,
                    max_steps: int | None = None) -> SegmentResult:
        """Execute (N, H, 7) targets; sub-envs in `takeover` are driven by the scripted expert instead.
        `max_steps` cuts the segment short (a decision every n_action_steps, or the run's last one)
        without ending the episode."""
        takeover = np.zeros(self.num_envs, dtype=bool) if takeover is None else takeover.astype(bool)
        if takeover.any():
            if self.expert is None:
                raise RuntimeError("takeover needs SegmentEnv(with_expert=True)")
            self.expert.reset(torch.as_tensor(takeover, device=self.unwrapped.device))  # fresh memory on takeover
        result = self._play(actions, takeover, self.expert, max_steps)
        self.episode_steps += result.num_steps
        self.success_once |= result.success.any(1)
        self.obs = {k: v.copy() for k, v in result.next_obs.items()}
        self.potential = result.potential.copy()
        self._reset_ended(result.done)
        return result

    def human_takeover(self) -> np.ndarray:
        """(N,) bool: sub-envs a person drives next (`robots/online.py`); nobody sits at a simulator."""
        return np.zeros(self.num_envs, dtype=bool)

    def expert_lookahead(self) -> SegmentResult:
        """The expert's segment from the current states, simulated and then undone (state, step count)."""
        if self.expert is None:
            raise RuntimeError("expert_lookahead needs SegmentEnv(with_expert=True)")
        state = self.unwrapped.get_state_dict()
        elapsed = self.unwrapped._elapsed_steps.clone()
        expert = copy.deepcopy(self.expert)
        expert.reset()
        try:
            return self._play(None, np.ones(self.num_envs, dtype=bool), expert)
        finally:
            self.unwrapped.set_state_dict(state)
            self.unwrapped._elapsed_steps = elapsed

    def drain_finished(self) -> list[dict]:
        out, self.finished_episodes = self.finished_episodes, []
        return out

    def close(self) -> None:
        self.env.close()
