"""The game's env interface (`game/segment_env.py`) over LeRobot's LIBERO-Object env, and the game's evaluation there.

`LiberoSegmentEnv` plays the Muscle's H absolute targets through LiberoEnv in `control_mode="absolute"`
(`envs/libero.py::absolute_command`), one env (LIBERO runs one MuJoCo scene per process). Episodes start from
placements LIBERO samples for each seed (`init_states=False`), never from the suite's init states the demos
started from; success ends an episode (sparse reward 1 on that step, no bootstrap), the step budget truncates it.
The scripted expert (`LiberoObjectExpert`) can take over a segment or be simulated ahead and undone
(`expert_lookahead`: MuJoCo's state, robosuite's clock and the gripper's integrated command restored), so the oracle Teacher (A4) and DAgger's
labels (A9) work here as in ManiSkill. LIBERO has no dense reward: `--env.reward=sparse` only.
"""

from __future__ import annotations

import copy

import numpy as np

from lerobot_magic.envs.libero import (LIBERO_EPISODE_STEPS, absolute_command, delta_to_target, libero_observation,
                                       libero_task_id, make_libero_object_env, tool_offset)
from lerobot_magic.envs.maniskill import OBS_ENV_STATE
from lerobot_magic.game.segment_env import SegmentResult, repeat_last_target


class LiberoSegmentEnv:
    num_envs = 1

    def __init__(self, task: str, obs_mode: str = "state", horizon: int = 16, max_episode_steps: int | None = None,
                 seed: int = 0, with_expert: bool = False, reward_mode: str = "sparse", seed_stride: int = 1, **_):
        if reward_mode != "sparse":
            raise ValueError(f"--env.reward={reward_mode}: LIBERO has no dense reward; use --env.reward=sparse")
        if obs_mode != "state":
            raise ValueError(f"--env.obs_type={obs_mode}: MAGIC's LIBERO env is state-only (privileged object pose); "
                             "use --env.obs_type=state")
        self.task_id = libero_task_id(task)
        if self.task_id is None:
            raise ValueError(f"LiberoSegmentEnv runs libero_object/<i> tasks; got {task!r}")
        self.task, self.horizon = task, horizon
        self.max_episode_steps = max_episode_steps or LIBERO_EPISODE_STEPS
        self.env = make_libero_object_env(self.task_id, control_mode="absolute", init_states=False)
        self.task_description = self.env.task_description
        self.expert = None
        if with_expert:
            from lerobot_magic.experts.libero_object import LiberoObjectExpert

            self.expert = LiberoObjectExpert()
        self.next_seed, self.seed_stride = seed, seed_stride
        self.episode_seed, self.episode_steps, self.success_once = seed, 0, False
        self.obs: dict[str, np.ndarray] = {}
        self.finished_episodes: list[dict] = []

    @property
    def next_seeds(self) -> list[int]:
        return [self.next_seed]

    def reset(self) -> dict[str, np.ndarray]:
        self.episode_seed, self.next_seed = self.next_seed, self.next_seed + self.seed_stride
        raw, _ = self.env.reset(seed=self.episode_seed)
        self.episode_steps, self.success_once, self.expert_driving = 0, False, False
        self.offset = tool_offset(self.env)  # fixed by the robot model; read where the scene is rebuilt
        self.obs = libero_observation(self.env, raw)
        self.object_rest_z = float(self.obs[OBS_ENV_STATE][0, 2])  # settled by LiberoEnv's reset: the expert's LOWER
        if self.expert is not None:
            self.expert.reset(self.object_rest_z)
        return self.obs

    def _play(self, actions: np.ndarray | None, expert, max_steps: int | None) -> SegmentResult:
        """Step H times (at most `max_steps`); `expert` (when given) drives instead of `actions` (1, H, 7)."""
        H = self.horizon
        executed = np.zeros((1, H, 7), dtype=np.float32)
        rewards = np.zeros((1, H), dtype=np.float32)
        success = np.zeros((1, H), dtype=bool)
        step_obs = {k: np.zeros((1, H, *v.shape[1:]), dtype=v.dtype) for k, v in self.obs.items()}
        obs, steps, terminated, truncated = self.obs, 0, False, False
        for k in range(min(H, max_steps or H)):
            for key, v in obs.items():
                step_obs[key][0, k] = v[0]
            target = delta_to_target(self.env, expert.act(self.env)) if expert is not None else actions[0, k]
            raw, _, _, _, info = self.env.step(absolute_command(target, self.offset))
            executed[0, k] = target
            obs = libero_observation(self.env, raw)
            steps += 1
            success[0, k] = rewards[0, k] = bool(info["is_success"])
            if success[0, k]:
                terminated = True
                break
            if self.episode_steps + steps >= self.max_episode_steps:
                truncated = True
                break
        repeat_last_target(executed, np.array([steps]))
        return SegmentResult(executed, rewards, success, np.array([steps]), np.array([terminated]),
                             np.array([truncated]), {k: v.copy() for k, v in obs.items()},
                             took_over=np.array([expert is not None]), step_obs=step_obs)

    def run_segment(self, actions: np.ndarray, takeover: np.ndarray | None = None,
                    max_steps: int | None = None) -> SegmentResult:
        """Execute (1, H, 7) targets, or the scripted expert's segment where `takeover`."""
        expert = None
        if takeover is not None and takeover[0]:
            if self.expert is None:
                raise RuntimeError("takeover needs LiberoSegmentEnv(with_expert=True)")
            if not self.expert_driving:  # fresh memory when a takeover begins (it reads the scene's phase), and
                self.expert.reset(self.object_rest_z)  # its phases carry across the takeover's segments
            expert = self.expert
        self.expert_driving = expert is not None
        result = self._play(actions, expert, max_steps)
        self.episode_steps += int(result.num_steps[0])
        self.success_once |= bool(result.success.any())
        self.obs = {k: v.copy() for k, v in result.next_obs.items()}
        if result.done[0]:
            self.finished_episodes.append({"seed": self.episode_seed, "length": self.episode_steps,
                                           "success_once": self.success_once})
            self.reset()
        return result

    def expert_lookahead(self) -> SegmentResult:
        """The expert's segment from the current state, simulated and then undone."""
        if self.expert is None:
            raise RuntimeError("expert_lookahead needs LiberoSegmentEnv(with_expert=True)")
        inner = self.env._env.env
        saved = inner.sim.get_state(), inner.timestep, inner.cur_time, inner.done
        # robosuite's Panda gripper integrates its command (`format_action`: current_action += speed * sign): state
        # outside MuJoCo's that a lookahead which opens or closes the hand would otherwise leave changed
        grippers = [robot.gripper for robot in inner.robots]
        gripper_commands = [np.array(g.current_action, copy=True) for g in grippers]
        expert = copy.deepcopy(self.expert)
        expert.reset(self.object_rest_z)  # from the scene's phase: the Learner may already hold the object
        try:
            return self._play(None, expert, None)
        finally:
            inner.sim.set_state(saved[0])
            inner.sim.forward()
            inner.timestep, inner.cur_time, inner.done = saved[1:]
            for gripper, command in zip(grippers, gripper_commands):
                gripper.current_action = command

    def human_takeover(self) -> np.ndarray:
        return np.zeros(1, dtype=bool)  # nobody sits at a simulator

    def drain_finished(self) -> list[dict]:
        out, self.finished_episodes = self.finished_episodes, []
        return out

    def close(self) -> None:
        self.env.close()

