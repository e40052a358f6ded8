"""Evaluate a LeRobot policy in ManiSkill the way ManiSkill's baselines report it.

Same observation path as `lerobot-eval` (our gym env -> LeRobot's `preprocess_observation` -> the
policy's processors), but in-process, without video rendering, and with ManiSkill's convention:
episodes run to the horizon (ignore_terminations) and both `success_once` and `success_at_end` are
reported.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm


@dataclass
class EvalResult:
    task: str
    n_episodes: int
    success_once: float  # fraction of episodes that succeeded at some step
    success_at_end: float  # fraction that were successful at the final step
    episode_success_once: list[bool] = field(default_factory=list)
    episode_success_at_end: list[bool] = field(default_factory=list)
    seeds: list[int] = field(default_factory=list)

    def save(self, path: str | Path) -> None:
        path = Path(path)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(json.dumps(asdict(self), indent=2))
        tmp.replace(path)


def evaluate_policy(policy, preprocessor, postprocessor, task: str = "PickCube-v1", n_episodes: int = 20,
                    seed: int = 1_000_000, obs_mode: str = "state", max_episode_steps: int | None = None,
                    progress: bool = True, on_step=None) -> EvalResult:
    """Roll out `policy` for `n_episodes` seeds (seed, seed + 1, ...). Seeds default far from the
    demo seeds (0..) so evaluation states were never demonstrated. `on_step(episode, sim, action, info)`,
    when given, sees every step (the unwrapped ManiSkill env, the executed action): a diagnostic reads
    the sim's own state there without a second rollout loop."""
    from lerobot.envs.utils import preprocess_observation

    from lerobot_magic.envs.lerobot_env import ManiSkillLeRobotEnv
    from lerobot_magic.envs.libero import libero_task_id

    if libero_task_id(task) is not None:
        if obs_mode != "state" or on_step is not None:
            raise ValueError(f"{task}: LIBERO evaluation is state-only and takes no on_step; got obs_mode={obs_mode!r}")
        return evaluate_libero_policy(policy, preprocessor, postprocessor, task, n_episodes, seed, max_episode_steps,
                                      progress)

    env = ManiSkillLeRobotEnv(task, obs_mode=obs_mode, render_mode=None, max_episode_steps=max_episode_steps,
                              ignore_terminations=True)
    once, at_end, seeds = [], [], []
    policy.eval()
    bar = tqdm(range(n_episodes), desc=f"eval {task}", disable=not progress)
    try:
        for i in bar:
            obs, _ = env.reset(seed=seed + i)
            policy.reset()
            info = {"success_once": False, "success_at_end": False}
            for _ in range(env._max_episode_steps):
                batch = preprocess_observation(add_batch_axis(obs))
                batch["task"] = [env.task_description]
                with torch.inference_mode():
                    action = postprocessor(policy.select_action(preprocessor(batch)))
                obs, _, terminated, truncated, info = env.step(action.cpu().numpy()[0])
                if on_step is not None:
                    on_step(i, env._env.unwrapped, action, info)
                if terminated or truncated:
                    break
            once.append(bool(info["success_once"]))
            at_end.append(bool(info["success_at_end"]))
            seeds.append(seed + i)
            bar.set_postfix(success_once=f"{np.mean(once):.0%}", success_at_end=f"{np.mean(at_end):.0%}")
    finally:
        env.close()
    return EvalResult(task=task, n_episodes=n_episodes, success_once=float(np.mean(once)),
                      success_at_end=float(np.mean(at_end)), episode_success_once=once,
                      episode_success_at_end=at_end, seeds=seeds)


def evaluate_libero_policy(policy, preprocessor, postprocessor, task: str, n_episodes: int = 20,
                           seed: int = 1_000_000, max_episode_steps: int | None = None,
                           progress: bool = True) -> EvalResult:
    """Roll out `policy` on libero_object/<i> (`envs/libero.py`): placements LIBERO samples for seeds seed,
    seed + 1, ... (never the suite's init states the demos start from), the policy's absolute targets executed by
    OSC_POSE in absolute mode, LIBERO's success ending an episode (so success_once equals success_at_end)."""
    from lerobot_magic.envs.libero import (LIBERO_EPISODE_STEPS, absolute_command, libero_observation, libero_task_id,
                                           make_libero_object_env, tool_offset)

    env = make_libero_object_env(libero_task_id(task), control_mode="absolute", init_states=False)
    steps = max_episode_steps or LIBERO_EPISODE_STEPS
    once, seeds = [], []
    policy.eval()
    bar = tqdm(range(n_episodes), desc=f"eval {task}", disable=not progress)
    try:
        for i in bar:
            raw, _ = env.reset(seed=seed + i)
            policy.reset()
            succeeded, offset = False, tool_offset(env)
            for _ in range(steps):
                batch = {k: torch.from_numpy(v) for k, v in libero_observation(env, raw).items()}
                batch["task"] = [env.task_description]
                with torch.inference_mode():
                    action = postprocessor(policy.select_action(preprocessor(batch)))
                raw, _, terminated, _, info = env.step(absolute_command(action.cpu().numpy()[0], offset))
                if info["is_success"]:
                    succeeded = True
                if terminated:
                    break
            once.append(succeeded)
            seeds.append(seed + i)
            bar.set_postfix(success=f"{np.mean(once):.0%}")
    finally:
        env.close()
    return EvalResult(task=task, n_episodes=n_episodes, success_once=float(np.mean(once)),
                      success_at_end=float(np.mean(once)), episode_success_once=once, episode_success_at_end=once,
                      seeds=seeds)


def add_batch_axis(obs: dict) -> dict:
    """One env's observation -> the (1, ...) arrays a vector env would return."""
    return {k: ({cam: img[None] for cam, img in v.items()} if k == "pixels" else v[None]) for k, v in obs.items()}
