"""magic-collect: record scripted-expert demonstrations into a LeRobotDataset v3.

    magic-collect --task PegInsertionSide-v1 --num-demos 100 --obs state --workers 2 \\
        --output datasets/peg_state --repo-id local/peg_state
    magic-collect --task PickCube-v1 --num-demos 100 --variant noisy_high --output ... --repo-id ...
    magic-collect ... --resume               # continue an interrupted collection of the same plan
    magic-collect --task StackCube-v1 --evaluate-expert 100 --seed 0   # only measure the expert

CPU sim (physx_cpu) runs one env per process, so --workers parallelises over processes; GPU sim
(--sim-backend gpu) batches --num-envs envs in one process.
"""

from __future__ import annotations

import argparse
import json

from lerobot_magic.envs.maniskill import TASKS


def build_parser() -> argparse.ArgumentParser:
    from lerobot_magic.experts.variants import VARIANTS

    p = argparse.ArgumentParser(prog="magic-collect", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="PickCube-v1", choices=sorted(TASKS))
    p.add_argument("--num-demos", type=int, default=50, help="episodes to keep")
    p.add_argument("--obs", choices=("state", "rgb"), default="state")
    p.add_argument("--output", help="dataset root; must not exist yet")
    p.add_argument("--repo-id", help="dataset repo id stored in the metadata, e.g. local/pickcube_state")
    p.add_argument("--seed", type=int, default=0, help="episode k uses seed + k")
    p.add_argument("--sim-backend", choices=("cpu", "gpu"), default="cpu")
    p.add_argument("--num-envs", type=int, default=1, help="envs batched in one process (gpu backend only)")
    p.add_argument("--workers", type=int, default=1, help="collection processes (cpu backend)")
    p.add_argument("--shard-size", type=int, default=0,
                   help="seeds per unit of work and of resumption (default: min(10, num-demos), at least num-envs)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted collection with the same arguments")
    p.add_argument("--hold-steps", type=int, default=5, help="an episode ends once success has held this many more steps")
    p.add_argument("--variant", default="clean", choices=sorted(VARIANTS), help="teacher quality (experts/variants.py)")
    p.add_argument("--variant-seed", type=int, default=0)
    p.add_argument("--keep-failed", action="store_true", help="also record episodes that never succeed")
    p.add_argument("--max-attempts", type=int, help="give up after this many seeds (default 2 * num-demos + 10)")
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
    from lerobot_magic.data.collection import CollectionPlan, collect_demos

    try:
        plan = CollectionPlan(
            task=args.task,
            num_demos=args.num_demos,
            obs_mode=args.obs,
            repo_id=args.repo_id,
            seed=args.seed,
            sim_backend=args.sim_backend,
            num_envs=args.num_envs,
            shard_size=args.shard_size,
            hold_steps=args.hold_steps,
            variant=args.variant,
            variant_seed=args.variant_seed,
            keep_failed=args.keep_failed,
            max_attempts=args.max_attempts,
        )
        summary = collect_demos(plan, args.output, workers=args.workers, resume=args.resume,
                                progress=not args.no_progress)
    except (FileExistsError, ValueError, RuntimeError) as err:
        raise SystemExit(f"magic-collect: {err}") from err
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
