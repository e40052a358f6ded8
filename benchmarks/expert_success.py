"""The nine scripted experts over 100 seeds: success and steps to success (docs/EXPERTS.md's table).

    .venv/bin/python benchmarks/expert_success.py --num_episodes=100 --seed=0

Each task runs on the CPU sim, one env, seeds seed .. seed + num_episodes - 1, within the task's step
budget (`TASKS[task].max_episode_steps`); an episode succeeds when ManiSkill's `success` is first
true. Writes `<results_dir>/expert_success.json` (per task: success rate, mean / max steps to
success, the failed seeds).
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import torch
from tqdm.auto import tqdm

from lerobot_magic.experts.base import EXPERTS
from lerobot_magic.scripts.cli import parse_config, save_config

REPO_ROOT = Path(__file__).resolve().parents[1]


@dataclass
class ExpertSuccessConfig:
    tasks: list[str] = field(default_factory=lambda: list(EXPERTS))
    num_episodes: int = 100
    seed: int = 0
    results_dir: Path = REPO_ROOT / "docs" / "results"
    progress: bool = True


def steps_to_success(task: str, seeds: list[int], progress: bool) -> list[int | None]:
    from lerobot_magic.envs.maniskill import make_maniskill_env, task_spec
    from lerobot_magic.experts.base import make_expert

    budget = task_spec(task).max_episode_steps
    env, expert, steps = make_maniskill_env(task, "state", max_episode_steps=budget), make_expert(task), []
    try:
        for seed in tqdm(seeds, desc=task, disable=not progress):
            env.reset(seed=seed)
            expert.reset()
            reached = None
            for t in range(budget):
                _, _, _, _, info = env.step(expert.act(env))
                if bool(info["success"].all()):
                    reached = t + 1
                    break
            steps.append(reached)
    finally:
        env.close()
    return steps


def main() -> None:
    cfg = parse_config(ExpertSuccessConfig, "benchmarks/expert_success.py")
    save_config(cfg, Path("outputs/benchmarks") / "expert_success_config.json")
    torch.set_num_threads(1)
    seeds = list(range(cfg.seed, cfg.seed + cfg.num_episodes))
    results = {}
    for task in cfg.tasks:
        start = time.time()
        steps = steps_to_success(task, seeds, cfg.progress)
        done = [s for s in steps if s is not None]
        results[task] = {"success_rate": len(done) / len(steps),
                         "mean_steps": round(sum(done) / max(len(done), 1), 1), "max_steps": max(done, default=None),
                         "failed_seeds": [seed for seed, s in zip(seeds, steps) if s is None],
                         "seconds": round(time.time() - start, 1)}
        print(task, json.dumps(results[task]), flush=True)
    report = {"num_episodes": cfg.num_episodes, "seed": cfg.seed, "sim": "physx_cpu, one env", "tasks": results,
              "command": " ".join([Path(sys.executable).name, *sys.argv])}
    cfg.results_dir.mkdir(parents=True, exist_ok=True)
    (cfg.results_dir / "expert_success.json").write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
