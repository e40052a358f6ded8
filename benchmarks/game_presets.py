"""The ablations of Section 3, measured: every preset plays the same game from the same offline checkpoint.

    .venv/bin/python benchmarks/game_presets.py --checkpoint=outputs/demo/train/checkpoints/last/pretrained_model \
        --env_steps=10000 --eval_episodes=20

For each preset (and each `--seeds` seed) `magic-finetune`'s `run_game` starts from `--checkpoint`,
plays `--env_steps` env steps of PickCube-v1 (sparse reward), and evaluates before, every
`--eval_freq` steps and after, on the same unseen seeds for every preset. Writes per run
`<output_root>/<preset>_s<seed>/` (metrics, curves, summary) and, in `--output_dir`,
`game_presets.json` and `game_presets.png` (success after the game per preset; eval curves).
A run whose summary exists is reused, so an interrupted benchmark continues.
"""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lerobot_magic.game.presets import PRESETS
from lerobot_magic.scripts.cli import parse_config, save_config

REPO_ROOT = Path(__file__).resolve().parents[1]


@dataclass
class GamePresetsConfig:
    checkpoint: Path | None = None  # offline pretrained_model folder (e.g. make demo's)
    presets: list[str] = field(default_factory=lambda: list(PRESETS))
    seeds: list[int] = field(default_factory=lambda: [0])
    task: str = "PickCube-v1"
    env_steps: int = 10_000
    eval_episodes: int = 20
    eval_freq: int = 2500
    output_root: Path = Path("outputs/bench_game")
    output_dir: Path = REPO_ROOT / "docs" / "results"


def main() -> None:

    args = parse_config(GamePresetsConfig, "benchmarks/game_presets.py")
    if args.checkpoint is None:
        raise SystemExit("benchmarks/game_presets.py: --checkpoint=<offline pretrained_model folder> is required")
    save_config(args, Path(args.output_root) / "game_presets_config.json")

    from lerobot_magic.game.config import GameConfig, GameEnvConfig, PolicySource
    from lerobot_magic.game.loop import run_game

    runs = {}
    for preset in args.presets:
        for seed in args.seeds:
            out = args.output_root / f"{preset}_s{seed}"
            summary_path = out / "summary.json"
            if summary_path.exists():
                summary = json.loads(summary_path.read_text())
            else:
                resume = (out / "checkpoints" / "last").exists()
                if out.exists() and not resume:
                    shutil.rmtree(out)  # interrupted before its first checkpoint: start it again
                start = time.time()
                summary = run_game(GameConfig(
                    policy=PolicySource(path=str(args.checkpoint)), env=GameEnvConfig(task=args.task),
                    output_dir=out, resume=resume, preset=preset, seed=seed, env_steps=args.env_steps,
                    eval_episodes=args.eval_episodes, eval_freq=args.eval_freq, save_freq=args.env_steps,
                    log_freq=25, rerun="off", progress=False))
                print(f"{preset} seed {seed}: {summary['success_before']} -> {summary['success_after']} "
                      f"({time.time() - start:.0f} s)", flush=True)
            runs[f"{preset}_s{seed}"] = summary

    table = {}
    for preset in args.presets:
        per_seed = [runs[f"{preset}_s{seed}"] for seed in args.seeds]
        after = np.array([[r["success_after"]["success_once"], r["success_after"]["success_at_end"]] for r in per_seed])
        table[preset] = {
            "description": PRESETS[preset].description,
            "success_once_after": float(after[:, 0].mean()), "success_once_after_std": float(after[:, 0].std()),
            "success_at_end_after": float(after[:, 1].mean()), "success_at_end_after_std": float(after[:, 1].std()),
            "success_once_before": per_seed[0]["success_before"]["success_once"],
            "success_at_end_before": per_seed[0]["success_before"]["success_at_end"],
            "beta_mean": per_seed[0]["beta"]["mean"], "queries_used": per_seed[0]["queries"]["used"],
            "wall_s": float(np.mean([r["wall_s"] for r in per_seed])),
            "evals": [r["evals"] for r in per_seed],
        }
    result = {"task": args.task, "checkpoint": str(args.checkpoint), "env_steps": args.env_steps,
              "eval_episodes": args.eval_episodes, "seeds": args.seeds, "presets": table}
    args.output_dir.mkdir(parents=True, exist_ok=True)
    (args.output_dir / "game_presets.json").write_text(json.dumps(result, indent=2))
    plot(table, args, args.output_dir / "game_presets.png")
    print(f"{'preset':6} {'once before':>12} {'once after':>11} {'end after':>10} {'beta':>6} {'queries':>8}")
    for preset, row in table.items():
        beta = "-" if row["beta_mean"] is None else f"{row['beta_mean']:.2f}"
        print(f"{preset:6} {row['success_once_before']:12.0%} {row['success_once_after']:11.0%} "
              f"{row['success_at_end_after']:10.0%} {beta:>6} {row['queries_used']:8d}")


def plot(table: dict, args, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (bars, curves) = plt.subplots(1, 2, figsize=(14, 5))
    names = list(table)
    x = np.arange(len(names))
    before = table[names[0]]["success_once_before"]
    bars.bar(x - 0.2, [table[n]["success_once_after"] for n in names], 0.4,
             yerr=[table[n]["success_once_after_std"] for n in names], label="success_once")
    bars.bar(x + 0.2, [table[n]["success_at_end_after"] for n in names], 0.4,
             yerr=[table[n]["success_at_end_after_std"] for n in names], label="success_at_end")
    bars.axhline(before, color="k", ls="--", lw=1, label=f"offline checkpoint (success_once {before:.0%})")
    bars.set_xticks(x, names)
    bars.set_ylim(0, 1)
    bars.set_title(f"after {args.env_steps} env steps, {args.eval_episodes} unseen seeds, seeds {args.seeds}")
    bars.legend(fontsize=8)
    for name in names:
        evals = table[name]["evals"][0]
        curves.plot([e["env_step"] for e in evals], [e["success_once"] for e in evals], "o-", label=name)
    curves.set_xlabel("env step")
    curves.set_ylabel("success_once")
    curves.set_ylim(0, 1)
    curves.set_title("evaluation during the game (first seed)")
    curves.legend(fontsize=8, ncol=2)
    fig.suptitle(f"MAGIC ablations on {args.task} (sparse reward, CPU)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
