"""magic-collect: record scripted-expert demonstrations into a LeRobotDataset v3.

    magic-collect --task=PegInsertionSide-v1 --num_demos=100 --obs=state --workers=2 \\
        --output=datasets/peg_state --repo_id=local/peg_state
    magic-collect --task=PickCube-v1 --num_demos=100 --variant=noisy_high --output=... --repo_id=...
    magic-collect --config_path=datasets/peg_state/meta/magic_collect_config.json --output=... # replay a run
    magic-collect ... --resume=true          # continue an interrupted collection of the same plan
    magic-collect --task=StackCube-v1 --evaluate_expert=100 --seed=0   # only measure the expert
    magic-collect --task=libero_object/0 --num_demos=50 --variant=noisy_high --output=... --repo_id=...
        # LIBERO-Object task 0 in LeRobot's libero env: the scripted stand-in for LIBERO's human demos
        # (data/collect_libero.py), init states 0, 1, ...; --obs=rgb also records both 128x128 cameras

CPU sim (physx_cpu) runs one env per process, so --workers parallelises over processes; GPU sim
(--sim_backend=gpu) batches --num_envs envs in one process. Flags follow LeRobot's draccus
convention (lerobot_magic/scripts/cli.py); the run's config is saved as
<output>/meta/magic_collect_config.json.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from lerobot_magic.envs.libero import LIBERO_OBJECT, libero_task_id
from lerobot_magic.envs.maniskill import TASKS
from lerobot_magic.scripts.cli import parse_config, save_config

CONFIG_NAME = "magic_collect_config.json"


@dataclass
class CollectConfig:
    task: str = "PickCube-v1"
    num_demos: int = 50  # episodes to keep
    obs: str = "state"  # "state" or "rgb"
    output: Path | None = None  # dataset root; must not exist yet (unless --resume=true)
    repo_id: str | None = None  # dataset repo id stored in the metadata, e.g. local/pickcube_state
    seed: int = 0  # episode k uses seed + k
    sim_backend: str = "cpu"  # "cpu" or "gpu"
    num_envs: int = 1  # envs batched in one process (gpu backend only)
    workers: int = 1  # collection processes (cpu backend)
    shard_size: int = 0  # seeds per unit of work and of resumption (0: min(10, num_demos), at least num_envs)
    resume: bool = False  # continue an interrupted collection with the same arguments
    hold_steps: int = 5  # an episode ends once success has held this many more steps
    variant: str = "clean"  # teacher quality (experts/variants.py)
    variant_seed: int = 0
    keep_failed: bool = False  # also record episodes that never succeed
    max_attempts: int | None = None  # give up after this many seeds (default 2 * num_demos + 10)
    evaluate_expert: int | None = None  # instead of recording, run the expert on N seeds and print its success rate
    progress: bool = True

    def validate(self) -> None:
        from lerobot_magic.experts.variants import VARIANTS

        tasks = sorted(TASKS) + [f"{LIBERO_OBJECT}<0-9>"]
        if libero_task_id(self.task) is not None:
            if self.sim_backend != "cpu" or self.workers != 1 or self.num_envs != 1 or self.resume or self.evaluate_expert:
                raise ValueError(f"--task={self.task} records in one LIBERO env (MuJoCo): no --sim_backend=gpu, "
                                 "--workers, --num_envs, --resume or --evaluate_expert "
                                 "(benchmarks/libero_expert_success.py measures the expert)")
            tasks = [self.task]
        for name, value, allowed in (("task", self.task, tasks), ("obs", self.obs, ["state", "rgb"]),
                                     ("sim_backend", self.sim_backend, ["cpu", "gpu"]),
                                     ("variant", self.variant, sorted(VARIANTS))):
            if value not in allowed:
                raise ValueError(f"--{name} must be one of {allowed}; got {value!r}")


def main(argv: list[str] | None = None) -> None:
    cfg = parse_config(CollectConfig, "magic-collect", argv)
    try:
        cfg.validate()
    except ValueError as err:
        raise SystemExit(f"magic-collect: {err}") from err
    if cfg.evaluate_expert:
        from lerobot_magic.experts.base import evaluate_expert

        rate = evaluate_expert(cfg.task, cfg.evaluate_expert, cfg.seed, cfg.sim_backend, cfg.num_envs)
        print(json.dumps({"task": cfg.task, "episodes": cfg.evaluate_expert, "seed": cfg.seed, "success_rate": rate}))
        return
    if not cfg.output or not cfg.repo_id:
        raise SystemExit("magic-collect: --output and --repo_id are required when recording")
    try:
        if libero_task_id(cfg.task) is not None:
            from lerobot_magic.data.collect_libero import collect_libero_object

            summary = collect_libero_object(libero_task_id(cfg.task), cfg.num_demos, cfg.output, cfg.repo_id,
                                            cfg.variant, cfg.variant_seed, render=cfg.obs == "rgb",
                                            progress=cfg.progress, hold_steps=cfg.hold_steps,
                                            max_attempts=cfg.max_attempts)
        else:
            summary = _collect_maniskill(cfg)
    except (FileExistsError, ValueError, RuntimeError) as err:
        raise SystemExit(f"magic-collect: {err}") from err
    save_config(cfg, Path(cfg.output) / "meta" / CONFIG_NAME)
    print(json.dumps(summary))


def _collect_maniskill(cfg: CollectConfig) -> dict:
    from lerobot_magic.data.collection import CollectionPlan, collect_demos

    plan = CollectionPlan(
        task=cfg.task,
        num_demos=cfg.num_demos,
        obs_mode=cfg.obs,
        repo_id=cfg.repo_id,
        seed=cfg.seed,
        sim_backend=cfg.sim_backend,
        num_envs=cfg.num_envs,
        shard_size=cfg.shard_size,
        hold_steps=cfg.hold_steps,
        variant=cfg.variant,
        variant_seed=cfg.variant_seed,
        keep_failed=cfg.keep_failed,
        max_attempts=cfg.max_attempts,
    )
    return collect_demos(plan, cfg.output, workers=cfg.workers, resume=cfg.resume, progress=cfg.progress)


if __name__ == "__main__":
    main()
