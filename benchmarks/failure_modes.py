"""Where a PickCube policy fails: per episode, whether the hand ever grasped the cube, how close the TCP came
to it, where the gripper first closed, how high the cube went and how close it came to the goal, and the scene it
started from (the cube's position and its yaw modulo the cube's 90-degree symmetry, the goal, their distance).

    .venv/bin/python benchmarks/failure_modes.py \
        --checkpoints='[outputs/fql/offline_n10_s0/checkpoints/last/pretrained_model]' --episodes=50

Rolls each checkpoint out with `evaluate_policy` (same env, same seeds `--seed`...), reading the sim's own
grasp check (`agent.is_grasping`) on every step through its `on_step` hook. Prints a summary per checkpoint and writes
`docs/results/<name>.json` with every episode.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from lerobot_magic.scripts.cli import parse_config

REPO_ROOT = Path(__file__).resolve().parents[1]


@dataclass
class FailureModesConfig:
    checkpoints: list[str] = field(default_factory=list)  # pretrained_model folders
    episodes: int = 50
    seed: int = 1_000_000  # tuning seeds by default
    num_threads: int = 1
    output_dir: Path = REPO_ROOT / "docs" / "results"
    name: str = "pickcube_failure_modes"


def rollout(policy, pre, post, seed: int, episodes: int) -> list[dict]:
    from lerobot_magic.evaluation import evaluate_policy

    rows = [{"seed": seed + i, "success": False, "grasped": False, "max_lift_m": 0.0,
             "min_goal_distance_m": float("inf"), "min_tcp_cube_distance_m": float("inf"),
             "first_close_offset_m": None, "scene": None} for i in range(episodes)]

    def record(episode: int, sim, action, info) -> None:
        row = rows[episode]
        tcp, cube, goal = sim.agent.tcp.pose.p[0], sim.cube.pose.p[0], sim.goal_site.pose.p[0]
        if row["scene"] is None:  # at the first step the cube still lies where the reset put it
            row["scene"] = scene(sim)
        row["grasped"] |= bool(sim.agent.is_grasping(sim.cube)[0])
        row["max_lift_m"] = max(row["max_lift_m"], float(cube[2]) - float(sim.cube_half_size))
        row["min_goal_distance_m"] = min(row["min_goal_distance_m"], float(torch.linalg.norm(goal - cube)))
        row["min_tcp_cube_distance_m"] = min(row["min_tcp_cube_distance_m"], float(torch.linalg.norm(tcp - cube)))
        if row["first_close_offset_m"] is None and float(action[0, 6]) < 0:  # the first "close" command
            row["first_close_offset_m"] = [round(float(x), 4) for x in tcp - cube]
        row["success"] |= bool(info["success_once"])

    evaluate_policy(policy, pre, post, "PickCube-v1", episodes, seed, progress=False, on_step=record)
    return rows


def scene(sim) -> dict:
    """The episode's layout in the world frame: the cube's xy and yaw (degrees modulo 90), the goal, and the
    goal's horizontal distance from the cube."""
    cube, goal, q = sim.cube.pose.p[0], sim.goal_site.pose.p[0], sim.cube.pose.q[0]  # q is (w, x, y, z)
    yaw = float(torch.rad2deg(2 * torch.atan2(q[3], q[0]))) % 90.0  # the cube lies flat: a rotation about z
    return {"cube_xy_m": [round(float(v), 4) for v in cube[:2]], "cube_yaw_mod90_deg": round(yaw, 1),
            "goal_m": [round(float(v), 4) for v in goal], "goal_horizontal_distance_m":
            round(float(torch.linalg.norm(goal[:2] - cube[:2])), 4)}


def summarise(rows: list[dict]) -> dict:
    failed = [r for r in rows if not r["success"]]
    never = [r for r in failed if not r["grasped"]]
    return {"episodes": len(rows), "success": sum(r["success"] for r in rows), "failed": len(failed),
            "failed_never_grasped": len(never), "failed_after_grasping": len(failed) - len(never),
            "never_grasped_median_min_tcp_cube_distance_m":
                float(np.median([r["min_tcp_cube_distance_m"] for r in never])) if never else None}


def main() -> None:
    import lerobot_policy_magic  # noqa: F401  (registers the policy)
    from lerobot.policies.factory import make_pre_post_processors
    from lerobot_policy_magic import MagicPolicy

    args = parse_config(FailureModesConfig, "benchmarks/failure_modes.py")
    if not args.checkpoints:
        raise SystemExit("benchmarks/failure_modes.py: --checkpoints='[<pretrained_model>, ...]' is required")
    torch.set_num_threads(args.num_threads)
    result = {"task": "PickCube-v1", "seed": args.seed, "episodes": args.episodes, "checkpoints": {}}
    for path in args.checkpoints:
        policy = MagicPolicy.from_pretrained(path)
        pre, post = make_pre_post_processors(policy.config, pretrained_path=path)
        torch.manual_seed(args.seed)
        rows = rollout(policy, pre, post, args.seed, args.episodes)
        result["checkpoints"][path] = {"summary": summarise(rows), "episodes": rows}
        print(path, json.dumps(result["checkpoints"][path]["summary"]), flush=True)
    args.output_dir.mkdir(parents=True, exist_ok=True)
    (args.output_dir / f"{args.name}.json").write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
