"""`magic-train`: offline MAGIC training from a state LeRobotDataset, in memory.

The same objective as `lerobot-train --policy.type=magic` (`MagicPolicy.forward`, the same optimiser
preset and parameter groups, `policy.update()` after each step) with batches cut from memory
(`lerobot_magic.data.in_memory`) instead of a parquet DataLoader, which on 2 CPU cores is what
bounds the step rate. It writes LeRobot's checkpoint layout, so `lerobot-eval`, `magic-finetune
--policy.path=...` and `from_pretrained` load the result:

    <output_dir>/checkpoints/last/pretrained_model/   config, weights, processors, train_config.json
    <output_dir>/metrics.jsonl                        one row per --log_freq steps
    <output_dir>/eval.json                            with --eval_episodes > 0 (ManiSkill convention)

    magic-train --dataset_root=datasets/pickcube_state --output_dir=outputs/train --steps=4000
    magic-train ... --num_demos=25 --time_budget_s=300 --policy.hidden_dim=256 --eval_episodes=50
"""

from __future__ import annotations

import json
import logging
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import draccus
import torch
from tqdm.auto import tqdm

import lerobot_policy_magic  # noqa: F401  (registers the policy type)
from lerobot_policy_magic import MagicConfig

from lerobot_magic.data.shipped import missing_dataset_hint, shipped_dataset
from lerobot_magic.scripts.cli import parse_config


@dataclass
class TrainConfig:
    dataset_root: Path = field(default_factory=shipped_dataset)  # LeRobotDataset v3 of expert demos (shipped)
    dataset_repo_id: str | None = None  # default: local/<folder name>
    num_demos: int | None = None  # train on the first N episodes (None: all)
    output_dir: Path = Path("outputs/train")  # replaced on every run
    steps: int = 4000  # optimiser steps
    time_budget_s: float | None = None  # stop earlier when training has run this long (wall clock)
    batch_size: int = 256
    seed: int = 1000
    log_freq: int = 100
    num_threads: int | None = None  # torch CPU threads (default: torch's choice)
    policy: MagicConfig = field(default_factory=lambda: MagicConfig(device="cpu", push_to_hub=False))
    # Evaluation after training (ManiSkill convention, lerobot_magic.evaluation); 0 = none.
    task: str | None = None  # ManiSkill task; default: the dataset's (from meta/magic_collection.json)
    eval_episodes: int = 0
    eval_seed: int = 1_000_000  # far from the demo seeds 0..: evaluation states were never demonstrated
    progress: bool = True


def dataset_task(root: Path) -> str | None:
    from lerobot_magic.data.recorder import COLLECTION_INFO, read_collection_info

    return read_collection_info(root).get("env_id") if (root / COLLECTION_INFO).exists() else None


def build(cfg: TrainConfig):
    """Dataset, policy, processors and in-memory batches for `cfg`."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
    from lerobot_magic.runtime import video_backend
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    from lerobot_magic.data.in_memory import InMemoryBatches
    from lerobot_magic.envs.maniskill import ACTION

    root = Path(cfg.dataset_root)
    if not (root / "meta" / "info.json").exists():
        raise FileNotFoundError(f"--dataset_root: {missing_dataset_hint(root)}")
    repo_id = cfg.dataset_repo_id or f"local/{root.name}"
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    episodes = None
    if cfg.num_demos is not None:
        if not 1 <= cfg.num_demos <= meta.total_episodes:
            raise ValueError(f"--num_demos must be in [1, {meta.total_episodes}] for {root}; got {cfg.num_demos}")
        episodes = list(range(cfg.num_demos))
    policy = make_policy(cfg.policy, ds_meta=meta)
    pre, post = make_pre_post_processors(policy.config, dataset_stats=meta.stats)
    c = policy.config
    delta = {k: c.observation_delta_indices for k in c.input_features}
    delta[ACTION] = c.action_delta_indices
    delta["next.reward"] = c.reward_delta_indices
    dataset = LeRobotDataset(repo_id, root=root, episodes=episodes, video_backend=video_backend())
    batches = InMemoryBatches(dataset, delta, preprocessor=pre)
    return policy, pre, post, batches


def save_checkpoint(policy, pre, post, cfg: TrainConfig, step: int) -> Path:
    """checkpoints/<step>/pretrained_model written in a hidden folder, renamed, `last` pointed at it."""
    ckpt_root = cfg.output_dir / "checkpoints"
    final = ckpt_root / f"{step:06d}"
    tmp = ckpt_root / f".{step:06d}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    model_dir = tmp / "pretrained_model"
    policy.save_pretrained(model_dir)
    pre.save_pretrained(model_dir)
    post.save_pretrained(model_dir)
    (model_dir / "train_config.json").write_text(json.dumps(draccus.encode(cfg), indent=2, default=str))
    shutil.rmtree(final, ignore_errors=True)
    tmp.rename(final)
    link, link_tmp = ckpt_root / "last", ckpt_root / ".last.tmp"
    link_tmp.unlink(missing_ok=True)
    link_tmp.symlink_to(final.name)
    link_tmp.replace(link)
    return final / "pretrained_model"


def train(cfg: TrainConfig) -> dict:
    """Train, save, optionally evaluate; returns the summary (also written to summary.json)."""
    if cfg.num_threads:
        torch.set_num_threads(cfg.num_threads)
    torch.manual_seed(cfg.seed)
    if cfg.output_dir.exists():
        shutil.rmtree(cfg.output_dir)
    cfg.output_dir.mkdir(parents=True)
    policy, pre, post, batches = build(cfg)
    policy.train()
    optimizer = policy.config.get_optimizer_preset().build(policy.get_optim_params())
    clip = policy.config.optimizer_grad_clip_norm
    generator = torch.Generator().manual_seed(cfg.seed)
    params = [p for group in optimizer.param_groups for p in group["params"]]
    metrics_file = open(cfg.output_dir / "metrics.jsonl", "w")
    start = time.perf_counter()
    step = 0
    bar = tqdm(total=cfg.steps, desc="magic-train", disable=not cfg.progress)
    try:
        while step < cfg.steps:
            if cfg.time_budget_s is not None and time.perf_counter() - start >= cfg.time_budget_s:
                break
            loss, info = policy.forward(batches.sample(cfg.batch_size, generator))
            if not torch.isfinite(loss):
                raise FloatingPointError(f"magic-train: loss is {loss.item()} at step {step}; info {info}")
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            grad_norm = torch.nn.utils.clip_grad_norm_(params, clip)
            optimizer.step()
            policy.update()
            step += 1
            bar.update(1)
            if step % cfg.log_freq == 0 or step == cfg.steps:
                row = {"step": step, "time_s": round(time.perf_counter() - start, 2), "loss": loss.item(),
                       "grad_norm": grad_norm.item(), **info}
                metrics_file.write(json.dumps(row) + "\n")
                metrics_file.flush()
                bar.set_postfix(loss=f"{loss.item():.3f}")
    finally:
        bar.close()
        metrics_file.close()
    train_s = time.perf_counter() - start
    model_dir = save_checkpoint(policy, pre, post, cfg, step)
    summary = {"steps": step, "train_s": round(train_s, 1), "steps_per_s": round(step / max(train_s, 1e-9), 2),
               "num_frames": len(batches), "num_episodes": batches.num_episodes, "checkpoint": str(model_dir)}
    if cfg.eval_episodes > 0:
        from lerobot_magic.evaluation import evaluate_policy

        task = cfg.task or dataset_task(Path(cfg.dataset_root)) or "PickCube-v1"
        result = evaluate_policy(policy, pre, post, task=task, n_episodes=cfg.eval_episodes, seed=cfg.eval_seed,
                                 progress=cfg.progress)
        result.save(cfg.output_dir / "eval.json")
        summary.update(task=task, success_once=result.success_once, success_at_end=result.success_at_end,
                       eval_seed=cfg.eval_seed, eval_episodes=cfg.eval_episodes)
    (cfg.output_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    logging.info("magic-train: %s", summary)
    return summary


def main() -> None:
    logging.basicConfig(level=logging.INFO)
    cfg = parse_config(TrainConfig, "magic-train")
    print(json.dumps(train(cfg), indent=2))


if __name__ == "__main__":
    main()
