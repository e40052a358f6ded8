"""The scripted LIBERO-Object expert over the suite's init states: success and steps to success.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/libero_expert_success.py --task_ids='[0,1,2]' --num_init_states=10

Runs LeRobot's `libero` env (LiberoEnv, libero_object, OSC_POSE relative, no rendering), one env, init states
0 .. num_init_states - 1 of each task (LeRobot loads them by episode index), within LeRobot's 280-step
libero_object budget; an episode succeeds when the env's `is_success` (LIBERO's `_check_success`) is first true.
Writes `<results_dir>/libero_expert_success.json` (per task: object, success rate, mean / max steps, failures,
seconds per episode).
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from lerobot_magic.scripts.cli import parse_config, save_config

REPO_ROOT = Path(__file__).resolve().parents[1]


@dataclass
class LiberoExpertSuccessConfig:
    task_ids: list[int] = field(default_factory=lambda: [0, 1, 2])
    num_init_states: int = 10
    max_steps: int = 280  # lerobot.envs.libero.TASK_SUITE_MAX_STEPS["libero_object"]
    results_dir: Path = REPO_ROOT / "docs" / "results"


def main() -> None:
    cfg = parse_config(LiberoExpertSuccessConfig, "benchmarks/libero_expert_success.py")
    save_config(cfg, Path("outputs/benchmarks") / "libero_expert_success_config.json")
    from lerobot_magic.envs.libero import make_libero_object_env
    from lerobot_magic.experts.libero_object import LiberoObjectExpert, rollout

    expert, results = LiberoObjectExpert(), {}
    for task_id in cfg.task_ids:
        start = time.time()
        env = make_libero_object_env(task_id)
        try:
            built = time.time()
            steps = [rollout(env, expert, i, cfg.max_steps) for i in range(cfg.num_init_states)]
            obj = env._env.env.obj_of_interest[0]
            task = env.task
        finally:
            env.close()
        done = [s for s in steps if s is not None]
        results[task_id] = {"task": task, "object": obj, "success_rate": len(done) / len(steps),
                            "mean_steps": round(sum(done) / max(len(done), 1), 1), "max_steps": max(done, default=None),
                            "steps": steps, "failed_init_states": [i for i, s in enumerate(steps) if s is None],
                            "build_seconds": round(built - start, 1),
                            "seconds_per_episode": round((time.time() - built) / len(steps), 1)}
        print(task_id, json.dumps(results[task_id]), flush=True)
    report = {"suite": "libero_object", "num_init_states": cfg.num_init_states, "max_steps": cfg.max_steps,
              "env": "lerobot.envs.libero.LiberoEnv (hf-libero, robosuite 1.4, OSC_POSE relative), hard resets, "
                     "no rendering, one env, 2 shared CPU cores",
              "expert": "lerobot_magic.experts.libero_object.LiberoObjectExpert (privileged sim state)",
              "tasks": results, "command": " ".join([Path(sys.executable).name, *sys.argv])}
    cfg.results_dir.mkdir(parents=True, exist_ok=True)
    (cfg.results_dir / "libero_expert_success.json").write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
