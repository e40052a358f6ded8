"""Replay of segment transitions: the unit both players learn from.

A transition is one decision of the Brain and the segment that followed it:
    obs/<key>        observation at the decision (raw: un-normalised, images uint8 (3, H, W))
    tau, subgoal     the executed segment in the segment encoding (relative to the TCP at the decision)
                     and the subgoal g the critics score (the Brain's own g, or the segment's last pose)
    tau_shifted      the segment `time_shift` steps later (the Teacher's time-shifted negative)
    reward           sum_k gamma^k r_k over the executed steps; num_steps of them (< H if the episode ended)
                     R_env sparse: 1 on the step that reaches success, which ends the episode
    terminated       the episode ended by success/failure inside the segment: no bootstrap
    truncated        the step budget ran out inside the segment: bootstrap (stored apart from terminated)
    next_obs/<key>   observation after the segment (the terminal one when the episode ended)
    expert           the segment is an expert's (a demo, a takeover or a DAgger label): a Teacher positive
    intervention     the segment came from an interaction (takeover or label), not the offline demos
    tau_expert       the expert's segment from the same state (the oracle Teacher's reference; = tau for demos)
Two buffers play the roles of the paper: D_E (demos + interventions, `expert` rows) and the online
buffer (every executed segment); the Learner samples both, mixed `demo_fraction` : 1 - demo_fraction.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from lerobot_magic.data.recorder import NEXT_DENSE_REWARD as DENSE_REWARD
from lerobot_magic.data.recorder import NEXT_REWARD as REWARD, NEXT_SUCCESS as SUCCESS
from lerobot_magic.envs.maniskill import ACTION, OBS_IMAGES_PREFIX, OBS_TCP_POSE
from lerobot_magic.game.segment_env import dense_step_reward
from lerobot_magic.learner.critics import segment_return
from lerobot_magic.learner.objective import segment_outcome
from lerobot_magic.segments import actions_to_segment, subgoal_of


class SegmentReplay:
    """A fixed-capacity ring buffer of transitions (dict of tensors with a leading batch axis)."""

    def __init__(self, capacity: int):
        if capacity < 1:
            raise ValueError(f"replay capacity must be >= 1; got {capacity}")
        self.capacity = capacity
        self.storage: dict[str, Tensor] = {}
        self.size = 0
        self.cursor = 0

    def __len__(self) -> int:
        return self.size

    def add(self, batch: dict[str, Tensor]) -> None:
        n = len(next(iter(batch.values())))
        if not self.storage:
            self.storage = {k: torch.zeros((self.capacity, *v.shape[1:]), dtype=v.dtype) for k, v in batch.items()}
        if set(batch) != set(self.storage):
            raise KeyError(f"transition keys {sorted(batch)} differ from the buffer's {sorted(self.storage)}")
        for start in range(0, n, self.capacity):  # a batch larger than the buffer keeps its newest rows
            chunk = {k: v[start : start + self.capacity] for k, v in batch.items()}
            m = len(next(iter(chunk.values())))
            idx = (self.cursor + torch.arange(m)) % self.capacity
            for k, v in chunk.items():
                self.storage[k][idx] = v.to(self.storage[k].dtype)
            self.cursor = int((self.cursor + m) % self.capacity)
            self.size = min(self.size + m, self.capacity)

    def sample(self, n: int, generator: torch.Generator | None = None) -> dict[str, Tensor]:
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = torch.randint(0, self.size, (n,), generator=generator)
        return {k: v[idx] for k, v in self.storage.items()}

    def ordered(self) -> dict[str, Tensor]:
        """Every stored row, oldest first (the ring's insertion order)."""
        start = self.cursor if self.size == self.capacity else 0
        idx = (start + torch.arange(self.size)) % self.capacity
        return {k: v[idx] for k, v in self.storage.items()}

    def where(self, key: str) -> Tensor:
        """Indices of rows whose boolean column `key` is set."""
        return torch.nonzero(self.storage[key][: self.size], as_tuple=False).squeeze(-1)

    def state_dict(self) -> dict:
        return {"capacity": self.capacity, "size": self.size, "cursor": self.cursor,
                "storage": {k: v[: self.size].clone() for k, v in self.storage.items()}}

    def load_state_dict(self, state: dict) -> None:
        self.__init__(state["capacity"])
        if state["size"]:
            self.add(state["storage"])
        self.size, self.cursor = state["size"], state["cursor"]


def episode_outcomes(terminated: Tensor, truncated: Tensor, reward: Tensor) -> tuple[Tensor, Tensor]:
    """(succeeded, finished) per row of one env's rows in play order: whether the row's episode ended
    in success (a rewarded termination), and whether it ended at all within these rows."""
    n = len(terminated)
    succeeded = torch.zeros(n, dtype=torch.bool)
    finished = torch.zeros(n, dtype=torch.bool)
    start = 0
    for i in torch.nonzero(terminated | truncated).squeeze(-1).tolist():
        succeeded[start : i + 1] = bool(terminated[i]) and float(reward[i]) > 0
        finished[start : i + 1] = True
        start = i + 1
    return succeeded, finished


def discounted_sum(rewards: Tensor, num_steps: Tensor, gamma: float) -> Tensor:
    """sum_{k < num_steps} gamma^k r_k for rewards (B, H): the critics' segment return, padded after the end."""
    after_end = torch.arange(rewards.shape[-1])[None] >= num_steps[:, None]
    return segment_return(rewards, gamma, after_end)


def shifted(actions: Tensor, shift: int) -> Tensor:
    """(B, H, 7) -> the same segment `shift` steps later, the last target repeated past its end."""
    H = actions.shape[1]
    idx = (torch.arange(H) + shift).clamp(max=H - 1)
    return actions[:, idx]


def to_tensor_obs(obs: dict[str, np.ndarray]) -> dict[str, Tensor]:
    """Env observation (LeRobot keys, images (N, H, W, 3) uint8) -> replay layout (images (N, 3, H, W))."""
    out = {}
    for k, v in obs.items():
        t = torch.from_numpy(np.ascontiguousarray(v))
        out[k] = t.permute(0, 3, 1, 2).contiguous() if k.startswith(OBS_IMAGES_PREFIX) else t.float()
    return out


def make_transitions(obs: dict[str, Tensor], actions: Tensor, subgoal: Tensor | None, rewards: Tensor,
                     num_steps: Tensor, terminated: Tensor, truncated: Tensor, next_obs: dict[str, Tensor],
                     expert: Tensor, intervention: Tensor, time_shift: int, gamma: float, position_scale: float,
                     tau_expert: Tensor | None = None, actions_shifted: Tensor | None = None) -> dict[str, Tensor]:
    """Build the replay rows of B segments from their executed `actions` (B, H, 7)."""
    tcp = obs[OBS_TCP_POSE]
    tau = actions_to_segment(actions, tcp, position_scale)
    shifted_actions = shifted(actions, time_shift) if actions_shifted is None else actions_shifted
    rows = {f"obs/{k}": v for k, v in obs.items()}
    rows.update({f"next_obs/{k}": v for k, v in next_obs.items()})
    rows.update(
        tau=tau,
        tau_shifted=actions_to_segment(shifted_actions, tcp, position_scale),
        subgoal=subgoal_of(tau) if subgoal is None else subgoal,
        reward=discounted_sum(rewards, num_steps, gamma),
        num_steps=num_steps.long(),
        terminated=terminated.bool(),
        truncated=truncated.bool(),
        expert=expert.bool(),
        intervention=intervention.bool(),
        tau_expert=tau if tau_expert is None else tau_expert,
    )
    return rows


def demo_transitions(root: str | Path, repo_id: str, horizon: int, time_shift: int, gamma: float,
                     position_scale: float, obs_keys: list[str], num_demos: int | None = None,
                     decision_steps: int | None = None, reward_mode: str = "sparse") -> dict[str, Tensor]:
    """Every frame of a LeRobotDataset of demos as the start of a segment transition.

    R_env is the online game's: 1 on the step that reaches success, which ends the episode
    (`SegmentEnv` keeps ManiSkill's termination on success). A recorded demo goes on holding the
    success for a few frames, and LeRobot datasets may reward every successful frame; so a row's
    segment ends at the first successful frame in its window (reward gamma^k, terminated, k + 1
    steps). Windows are clamped to the episode as LeRobot pads delta timestamps; an episode that
    ends inside a window without success is truncated (kept failures). `num_demos` keeps the first N
    episodes. Each row plans the demo's H-step window but runs only its first `decision_steps` (default
    H) before the next decision, as the game runs the Learner's segments. `reward_mode` is the game's
    (`segment_env.REWARD_MODES`); the dense ones read the dataset's `next.dense_reward`.
    """
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot_magic.runtime import video_backend

    episodes = None
    if num_demos is not None:
        from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

        total = LeRobotDatasetMetadata(repo_id, root=root).total_episodes
        if not 1 <= num_demos <= total:
            raise ValueError(f"num_demos={num_demos} but {str(root)!r} holds {total} episodes")
        episodes = list(range(num_demos))
    dataset = LeRobotDataset(repo_id, root=root, episodes=episodes, video_backend=video_backend())
    columns = dataset.hf_dataset.with_format("torch")[:]
    missing = [k for k in [*obs_keys, ACTION, "episode_index"] if k not in columns]
    if SUCCESS not in columns and REWARD not in columns:
        missing.append(f"{SUCCESS} (or {REWARD})")
    if missing:
        raise KeyError(f"dataset {str(root)!r} lacks {missing}; it has {sorted(columns)}")
    if reward_mode != "sparse" and DENSE_REWARD not in columns:
        raise KeyError(f"--env.reward={reward_mode} gives the demo rows ManiSkill's dense reward, but dataset "
                       f"{str(root)!r} has no {DENSE_REWARD!r} column: collect it again with magic-collect (which "
                       f"records it), or play with --env.reward=sparse")
    succeeded = columns[SUCCESS] if SUCCESS in columns else columns[REWARD] > 0
    obs = {k: columns[k] if k.startswith(OBS_IMAGES_PREFIX) else columns[k].float() for k in obs_keys}
    return frame_transitions(obs, columns[ACTION], succeeded, columns["episode_index"], horizon, time_shift,
                             gamma, position_scale, decision_steps, intervention=False, reward_mode=reward_mode,
                             dense_reward=columns[DENSE_REWARD] if reward_mode != "sparse" else None)


def frame_transitions(obs: dict[str, Tensor], actions: Tensor, succeeded: Tensor, episode_index: Tensor,
                      horizon: int, time_shift: int, gamma: float, position_scale: float,
                      decision_steps: int | None = None, intervention: bool = False, reward_mode: str = "sparse",
                      dense_reward: Tensor | None = None) -> dict[str, Tensor]:
    """Every frame of recorded episodes as the start of an expert segment transition (see
    `demo_transitions` for the reward and window rules). Inputs are per frame, episodes contiguous:
    `obs` (n, ...), `actions` (n, 7) executed `pd_ee_pose` targets, `succeeded` (n,) the frame's
    `next.success`, `episode_index` (n,), and for the dense reward modes `dense_reward` (n,) the frame's
    `next.dense_reward`, phi(s_{t+1}). The game uses it for its own successful episodes too, so
    they join D_E exactly as a demo would (`intervention` marks rows the game produced).

    Segments end where the sparse rule says (success or the episode's end); the dense modes change only
    the per-step rewards. phi(s_t) is the previous frame's next.dense_reward; a recording has no reward
    before its first action, so an episode's first frame takes its own (the first step moves the hand by
    millimetres, and a constant per state moves no gradient w.r.t. the subgoal)."""
    episode = episode_index.reshape(-1)
    n = len(episode)
    ends = torch.zeros(n, dtype=torch.long)
    for e in episode.unique():
        rows = torch.nonzero(episode == e).squeeze(-1)
        ends[rows] = rows.max() + 1
    t = torch.arange(n)
    last = ends - 1
    window = lambda offset: torch.minimum(t[:, None] + offset + torch.arange(horizon)[None], last[:, None])  # noqa: E731
    actions = actions.float()
    succeeded = succeeded.reshape(n).bool()
    after_end = torch.arange(horizon)[None] >= (ends - t)[:, None]  # window steps past the episode
    not_run = after_end | (torch.arange(horizon)[None] >= (decision_steps or horizon))  # or after the decision
    rewards = (succeeded[window(0)] & ~not_run).float()  # R_env sparse: 1 on each successful step
    _, num_steps, reaches_success = segment_outcome(rewards, not_run, gamma)  # the objective's own rule
    if reward_mode != "sparse":
        if dense_reward is None:
            raise ValueError(f"reward_mode={reward_mode!r} needs each frame's dense_reward")
        next_phi = dense_reward.reshape(n).float()
        first = torch.ones(n, dtype=torch.bool)
        first[1:] = episode[1:] != episode[:-1]
        phi = torch.where(first, next_phi, torch.roll(next_phi, 1))
        dense = dense_step_reward(reward_mode, succeeded[window(0)].float(), phi[window(0)], next_phi[window(0)], gamma)
        rewards = torch.where(not_run, torch.zeros_like(dense), dense)  # discounted_sum stops at num_steps
    ends_inside = t + num_steps >= ends
    next_index = torch.minimum(t + num_steps, last)
    return make_transitions(
        obs=obs,
        actions=actions[window(0)],
        subgoal=None,
        rewards=rewards,
        num_steps=num_steps,
        terminated=reaches_success,
        truncated=ends_inside & ~reaches_success,
        next_obs={k: v[next_index] for k, v in obs.items()},
        expert=torch.ones(n, dtype=torch.bool),
        intervention=torch.full((n,), intervention, dtype=torch.bool),
        time_shift=time_shift, gamma=gamma, position_scale=position_scale,
        actions_shifted=actions[window(time_shift)],
    )
