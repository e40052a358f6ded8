"""Collect 100 expert demos for each of the nine tasks and report success and demos per minute.

    .venv/bin/python benchmarks/collection_rate.py --num_demos=100 --workers=2 --obs=state

Runs `magic-collect`'s machinery (`collect_demos`) task by task into `--output_root/<task>_<obs>`
(an existing complete dataset is reused, an interrupted one resumed), and writes
`collection_rate.json` and `collection_rate.md` (the table in docs/EXPERTS.md) with, per task (a task whose
dataset and figures exist from an earlier run is reported from that run):
  success_rate      kept / seeds tried: an episode counts only if success then holds 5 more steps,
                    within the task's step budget (stricter than ManiSkill's success_once)
  demos_per_minute  wall-clock rate of this run (excludes demos reused from an earlier run)
  mean/max length   steps per kept episode
"""

from __future__ import annotations

import json
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lerobot_magic.envs.maniskill import TASKS
from lerobot_magic.scripts.cli import parse_config, save_config

REPO_ROOT = Path(__file__).resolve().parents[1]


def episode_lengths(root: Path, repo_id: str) -> np.ndarray:
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    meta = LeRobotDatasetMetadata(repo_id, root=root)
    return np.asarray(meta.episodes["length"])


@dataclass
class CollectionRateConfig:
    tasks: list[str] = field(default_factory=lambda: list(TASKS))
    num_demos: int = 100
    obs: str = "state"  # "state" or "rgb"
    workers: int = 2
    sim_backend: str = "cpu"  # "cpu" or "gpu"
    num_envs: int = 1
    output_root: Path = REPO_ROOT / "outputs" / "datasets"
    progress: bool = True


def main() -> None:

    args = parse_config(CollectionRateConfig, "benchmarks/collection_rate.py")
    save_config(args, Path(args.output_root) / "collection_rate_config.json")

    from lerobot_magic.data.collection import CollectionPlan, collect_demos
    from lerobot_magic.data.recorder import read_collection_info

    out = Path(args.output_root)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for task in args.tasks:
        slug = f"{task.split('-')[0].lower()}_{args.obs}"
        root, repo_id = out / slug, f"local/{slug}"
        plan = CollectionPlan(task, args.num_demos, args.obs, repo_id, sim_backend=args.sim_backend,
                              num_envs=args.num_envs, shard_size=max(10, args.num_envs))
        row_file = out / "rates" / f"{slug}.json"  # this task's figures, kept for runs that reuse the data
        started = time.time()
        if root.exists() and row_file.exists():
            rows.append(json.loads(row_file.read_text()))
            print(json.dumps(rows[-1]), flush=True)
            continue
        summary = {}
        if not root.exists():
            summary = collect_demos(plan, root, workers=args.workers, resume=True, progress=args.progress)
        info = read_collection_info(root)
        lengths = episode_lengths(root, repo_id)
        row = {
            "task": task,
            "difficulty": TASKS[task].difficulty,
            "demos": len(lengths),
            "seeds_tried": info["seeds_tried"],
            "success_rate": info["expert_success_rate"],
            "mean_length": float(lengths.mean()),
            "max_length": int(lengths.max()),
            "step_budget": TASKS[task].max_episode_steps,
            "demos_per_minute": summary.get("demos_per_minute"),
            "seconds": summary.get("seconds", time.time() - started),
            "root": str(root),
        }
        row_file.parent.mkdir(exist_ok=True)
        row_file.write_text(json.dumps(row, indent=2))
        rows.append(row)
        print(json.dumps(row), flush=True)
    results = {
        "rows": rows,
        "workers": args.workers,
        "sim_backend": args.sim_backend,
        "obs": args.obs,
        "machine": f"{platform.processor() or platform.machine()}, {__import__('os').cpu_count()} cores",
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
    }
    (out / "collection_rate.json").write_text(json.dumps(results, indent=2))
    lines = [
        f"| task | level | success (held) | seeds tried | mean / max length | budget | demos/min ({args.workers} workers) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        rate = f"{r['demos_per_minute']:.1f}" if r["demos_per_minute"] else "reused"
        lines.append(f"| {r['task']} | {r['difficulty']} | {100 * r['success_rate']:.0f} % | {r['seeds_tried']} | "
                     f"{r['mean_length']:.0f} / {r['max_length']} | {r['step_budget']} | {rate} |")
    (out / "collection_rate.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
