"""`magic-demo` (`make demo`): the main job, offline, on embedded defaults.

1. Offline pretraining on the PickCube-v1 demos shipped in datasets/pickcube_state, for a short CPU
   budget: `magic-train` (the same objective, batches in memory; default) or the real CLI
   `lerobot-train --policy.type=magic` (`--trainer=lerobot-train`).
2. A short online game from that checkpoint (`magic-finetune`, preset A0: learned Teacher, gradient-
   agreement coupling, sparse reward), which evaluates the policy before and after on the same unseen
   seeds in ManiSkill PickCube-v1 (CPU sim), ManiSkill's convention (success_once / success_at_end).
3. Plots (offline losses, game curves), the rerun recording of beta_t (game/game.rrd) and a summary JSON.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path


from lerobot_magic.data.shipped import missing_dataset_hint, shipped_dataset
from lerobot_magic.scripts.cli import parse_config, save_config


@dataclass
class DemoConfig:
    dataset_root: Path = field(default_factory=shipped_dataset)  # LeRobotDataset v3 of expert demos (shipped)
    dataset_repo_id: str = "local/pickcube_state"
    output_dir: Path = Path("outputs/demo")  # replaced on every run
    task: str = "PickCube-v1"
    trainer: str = "magic-train"  # "magic-train" (in memory, about 4 min) or "lerobot-train" (parquet DataLoader)
    steps: int = 3000  # optimiser steps (lerobot-train at batch 32 manages about 1500 in 10 min on 2 CPU cores)
    batch_size: int = 256
    num_workers: int = 2  # lerobot-train only: LeRobot's parquet reads, not the model, bound its step rate on CPU
    log_freq: int = 100
    eval_episodes: int = 20
    eval_seed: int = 1_000_000  # far from the demo seeds 0..49: evaluation states were never demonstrated
    seed: int = 1000
    policy_args: list[str] = field(default_factory=list)  # extra --policy.* flags for lerobot-train
    game_preset: str = "A0"
    game_steps: int = 10_000  # env steps of the online game (0: offline only); about 4 minutes on 2 cores
    game_eval_freq: int = 2500  # env steps between evaluations during the game (the eval curve)


def _lerobot_train() -> str:
    local = Path(sys.executable).with_name("lerobot-train")
    return str(local) if local.exists() else (shutil.which("lerobot-train") or "lerobot-train")


def train(cfg: DemoConfig) -> Path:
    train_dir = cfg.output_dir / "train"
    if cfg.trainer not in ("magic-train", "lerobot-train"):
        raise ValueError(f"--trainer must be 'magic-train' or 'lerobot-train'; got {cfg.trainer!r}")
    if cfg.trainer == "magic-train":
        local = Path(sys.executable).with_name("magic-train")
        cmd = [str(local) if local.exists() else "magic-train", f"--dataset_root={cfg.dataset_root}",
               f"--dataset_repo_id={cfg.dataset_repo_id}", f"--output_dir={train_dir}", f"--steps={cfg.steps}",
               f"--batch_size={cfg.batch_size}", f"--log_freq={cfg.log_freq}", f"--seed={cfg.seed}",
               *cfg.policy_args]
        print("$ " + " ".join(cmd), flush=True)
        if subprocess.run(cmd, env=dict(os.environ, HF_HUB_OFFLINE="1")).returncode:  # its tqdm bar shows progress
            raise SystemExit("magic-train failed (its error is above)")
        return train_dir / "checkpoints" / "last" / "pretrained_model"
    cmd = [
        _lerobot_train(), "--policy.type=magic",
        f"--dataset.repo_id={cfg.dataset_repo_id}", f"--dataset.root={cfg.dataset_root}",
        f"--output_dir={train_dir}", f"--steps={cfg.steps}", f"--batch_size={cfg.batch_size}",
        f"--num_workers={cfg.num_workers}", f"--log_freq={cfg.log_freq}", f"--save_freq={cfg.steps}",
        f"--seed={cfg.seed}", "--policy.push_to_hub=false", "--policy.device=cpu", "--wandb.enable=false",
        *cfg.policy_args,
    ]
    print("$ " + " ".join(cmd), flush=True)
    env = dict(os.environ, HF_HUB_OFFLINE="1")
    log_path = cfg.output_dir / "train.log"
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env)
        # tee byte for byte, so LeRobot's tqdm bar still redraws in place on the terminal
        while chunk := proc.stdout.read1(4096):
            log.write(chunk)
            sys.stdout.buffer.write(chunk)
            sys.stdout.flush()
        if proc.wait() != 0:
            raise SystemExit(f"lerobot-train failed (exit {proc.returncode}); see {log_path}")
    return train_dir / "checkpoints" / "last" / "pretrained_model"


_METRIC = re.compile(r"(?<![\w/])([a-z_]+(?:/[a-z_]+)?):(-?[0-9.]+(?:e-?[0-9]+)?)\b")


def parse_training_log(log_path: Path) -> list[dict[str, float]]:
    """LeRobot's per-log-step lines ("step:25 smpl:800 ... loss:1.23 teacher/infonce_loss:1.5 ...")."""
    rows = []
    for line in log_path.read_text().splitlines():
        if " loss:" not in line or "updt_s:" not in line:
            continue
        rows.append({k: float(v) for k, v in _METRIC.findall(line.split("ot_train.py", 1)[-1])})
    return rows


def plot_losses(rows: list[dict[str, float]], log_freq: int, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [
        ("total", ["loss"]),
        ("Teacher", ["teacher/infonce_loss", "teacher/fm_loss"]),
        ("Teacher ranking", ["teacher/infonce_accuracy"]),
        ("Learner flows", ["muscle/loss", "brain/loss"]),
        ("Dual critic (TD)", ["critic/q_task_loss", "critic/q_shaped_loss"]),
        ("Coupling", ["coupling/beta_mean"]),
    ]
    steps = [log_freq * (i + 1) for i in range(len(rows))]
    fig, axes = plt.subplots(2, 3, figsize=(13, 7))
    for ax, (title, keys) in zip(axes.flat, panels):
        for key in keys:
            values = [r.get(key, float("nan")) for r in rows]
            ax.plot(steps, values, label=key)
        ax.set_title(title)
        ax.set_xlabel("training step")
        ax.legend(fontsize=8)
        if title in ("total", "Learner flows", "Dual critic (TD)"):
            ax.set_yscale("log")
    fig.suptitle("MAGIC offline training on PickCube-v1 demos")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_demo(cfg: DemoConfig) -> dict:
    from lerobot_magic.envs.maniskill import ensure_vulkan_icd

    ensure_vulkan_icd()
    if not (Path(cfg.dataset_root) / "meta" / "info.json").exists():
        raise FileNotFoundError(f"--dataset_root: {missing_dataset_hint(Path(cfg.dataset_root))}")
    if cfg.output_dir.exists():
        shutil.rmtree(cfg.output_dir)
    cfg.output_dir.mkdir(parents=True)
    save_config(cfg, cfg.output_dir / "demo_config.json")

    checkpoint = train(cfg)
    if cfg.trainer == "magic-train":
        metrics = cfg.output_dir / "train" / "metrics.jsonl"
        rows = [json.loads(line) for line in metrics.read_text().splitlines()]
    else:
        rows = parse_training_log(cfg.output_dir / "train.log")
    plot_losses(rows, cfg.log_freq, cfg.output_dir / "training_losses.png")
    summary = {"checkpoint": str(checkpoint), "train_steps": cfg.steps, "final_metrics": rows[-1] if rows else {},
               "eval_episodes": cfg.eval_episodes, "config": {k: str(v) for k, v in asdict(cfg).items()}}
    if cfg.game_steps > 0:
        summary.update(play_game(cfg, checkpoint))
    else:
        summary.update(evaluate_offline(cfg, checkpoint))
    (cfg.output_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    before, after = summary["success_before"], summary.get("success_after")
    print(f"\nPickCube-v1 over {cfg.eval_episodes} unseen seeds, offline policy: success_once = "
          f"{before['success_once']:.0%}, success_at_end = {before['success_at_end']:.0%}")
    if after is not None:
        print(f"after {summary['game']['env_steps']} env steps of game {cfg.game_preset}: success_once = "
              f"{after['success_once']:.0%}, success_at_end = {after['success_at_end']:.0%}")
        print(f"game curves: {cfg.output_dir / 'game' / 'game_curves.png'}\nbeta_t in rerun: "
              f"rerun {cfg.output_dir / 'game' / 'game.rrd'}")
    print(f"offline checkpoint: {checkpoint}\nloss plot: {cfg.output_dir / 'training_losses.png'}")
    return summary


def evaluate_offline(cfg: DemoConfig, checkpoint: Path) -> dict:
    import lerobot_policy_magic  # noqa: F401  (registers the policy type)
    from lerobot.policies.factory import make_pre_post_processors
    from lerobot_policy_magic import MagicPolicy

    from lerobot_magic.evaluation import evaluate_policy

    policy = MagicPolicy.from_pretrained(checkpoint)
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(checkpoint))
    result = evaluate_policy(policy, pre, post, task=cfg.task, n_episodes=cfg.eval_episodes, seed=cfg.eval_seed)
    result.save(cfg.output_dir / "eval.json")
    return {"success_before": {"success_once": result.success_once, "success_at_end": result.success_at_end}}


def play_game(cfg: DemoConfig, checkpoint: Path) -> dict:
    from lerobot_magic.game.config import GameConfig, GameEnvConfig, PolicySource
    from lerobot_magic.game.loop import run_game

    game = run_game(GameConfig(
        policy=PolicySource(path=str(checkpoint)), env=GameEnvConfig(task=cfg.task),
        dataset_root=cfg.dataset_root, dataset_repo_id=cfg.dataset_repo_id, output_dir=cfg.output_dir / "game",
        preset=cfg.game_preset, seed=cfg.seed, env_steps=cfg.game_steps, eval_episodes=cfg.eval_episodes,
        eval_seed=cfg.eval_seed, eval_freq=cfg.game_eval_freq, save_freq=cfg.game_steps, log_freq=cfg.log_freq,
        rerun="save"))
    return {"success_before": game["success_before"], "success_after": game["success_after"],
            "game": {k: game[k] for k in ("preset", "env_steps", "learner_updates", "episodes", "beta",
                                          "checkpoint", "rerun", "wall_s")}}


def main() -> None:
    run_demo(parse_config(DemoConfig, "magic-demo"))


if __name__ == "__main__":
    main()
