"""magic-collect: record scripted-expert demonstrations into a LeRobotDataset v3.

    magic-collect --task PickCube-v1 --num-demos 50 --obs state \
        --output datasets/pickcube_state --repo-id local/pickcube_state --seed 0
    magic-collect --evaluate-expert 100 --seed 0     # only measure the expert's success rate
"""

from __future__ import annotations

import argparse
import json

from lerobot_magic.envs.maniskill import TASKS


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="magic-collect", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="PickCube-v1", choices=sorted(TASKS))
    p.add_argument("--num-demos", type=int, default=50, help="successful episodes to keep")
    p.add_argument("--obs", choices=("state", "rgb"), default="state")
    p.add_argument("--output", help="dataset root; must not exist yet")
    p.add_argument("--repo-id", help="dataset repo id stored in the metadata, e.g. local/pickcube_state")
    p.add_argument("--seed", type=int, default=0, help="episode k uses seed + k")
    p.add_argument("--sim-backend", choices=("cpu", "gpu"), default="cpu")
    p.add_argument("--num-envs", type=int, default=1, help="parallel envs (gpu backend only)")
    p.add_argument("--hold-steps", type=int, default=5, help="an episode ends once success has held this many more steps")
    p.add_argument(
        "--evaluate-expert",
        type=int,
        metavar="N",
        help="instead of recording, run the expert on seeds seed..seed+N-1 and print its success rate",
    )
    p.add_argument("--no-progress", action="store_true")
    return p


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    if args.evaluate_expert:
        from lerobot_magic.experts.base import evaluate_expert

        rate = evaluate_expert(args.task, args.evaluate_expert, args.seed, args.sim_backend, args.num_envs)
        print(json.dumps({"task": args.task, "episodes": args.evaluate_expert, "seed": args.seed, "success_rate": rate}))
        return
    if not args.output or not args.repo_id:
        raise SystemExit("magic-collect: --output and --repo-id are required when recording")
    if args.num_demos < 1:
        raise SystemExit("magic-collect: --num-demos must be >= 1")
    from lerobot_magic.data.recorder import collect_demos

    try:
        summary = collect_demos(
            task=args.task,
            num_demos=args.num_demos,
            obs_mode=args.obs,
            output=args.output,
            repo_id=args.repo_id,
            seed=args.seed,
            sim_backend=args.sim_backend,
            num_envs=args.num_envs,
            hold_steps=args.hold_steps,
            progress=not args.no_progress,
        )
    except (FileExistsError, ValueError) as err:
        raise SystemExit(f"magic-collect: {err}") from err
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
