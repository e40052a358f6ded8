"""Offline MAGIC success against the number of demos: `magic-train` on the first N episodes of a
dataset for a fixed number of steps (or a wall-clock budget), evaluated on unseen seeds (ManiSkill
convention).

    .venv/bin/python benchmarks/demo_curve.py --dataset_root=outputs/datasets/pickcube_200 \
        --num_demos='[10,25,50,100,200]' --seeds='[0,1,2]' --steps=3000 --eval_episodes=50 --eval_seed=3000000

A step count (default 3000, what magic-train reaches in 300 s on an idle 2-core machine) keeps the
result independent of machine load; each run's training time is recorded beside it.
    .venv/bin/python benchmarks/demo_curve.py --dataset_root=outputs/datasets/stackcube_100 \
        --task=StackCube-v1 --num_demos='[100]' --name=stackcube                    # another task

Per run `<output_root>/<name>_n<N>_s<seed>.json` (finished runs are reused, so an interrupted
benchmark continues; `--reuse=<peers output_root>` takes MAGIC's runs of benchmarks/peers.py for the
same number of demos, with their own step counts); `<results_dir>/<name>_demo_curve.json` and `.png` (mean +- std over seeds).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lerobot_magic.scripts.cli import parse_config, save_config

REPO_ROOT = Path(__file__).resolve().parents[1]


@dataclass
class CurveConfig:
    dataset_root: Path = Path("outputs/datasets/pickcube_200")
    task: str = "PickCube-v1"
    name: str = "pickcube"  # prefix of run and result files
    num_demos: list[int] = field(default_factory=lambda: [10, 25, 50, 100, 200])
    seeds: list[int] = field(default_factory=lambda: [0, 1, 2])
    steps: int | None = 3000  # optimiser steps per run (None: train for budget_s instead)
    budget_s: float = 300.0  # training wall clock per run when steps is None
    num_threads: int | None = None  # torch threads of each run (1 when two benchmarks share 2 cores)
    magic_args: list[str] = field(default_factory=list)  # extra magic-train flags
    eval_episodes: int = 50
    eval_seed: int = 3_000_000
    output_root: Path = Path("outputs/demo_curve")
    results_dir: Path = REPO_ROOT / "docs" / "results"
    reuse: Path | None = None  # a benchmarks/peers.py output_root whose magic_s<seed>.json cover a num_demos


def run_one(cfg: CurveConfig, n: int, seed: int) -> dict:
    out = cfg.output_root / f"{cfg.name}_n{n}_s{seed}"
    shutil.rmtree(out, ignore_errors=True)
    local = Path(sys.executable).with_name("magic-train")
    cmd = [str(local) if local.exists() else "magic-train", f"--dataset_root={cfg.dataset_root}",
           f"--num_demos={n}", f"--output_dir={out}",
           *([f"--steps={cfg.steps}"] if cfg.steps else ["--steps=1000000", f"--time_budget_s={cfg.budget_s}"]),
           *([f"--num_threads={cfg.num_threads}"] if cfg.num_threads else []),
           f"--seed={seed}", f"--task={cfg.task}", f"--eval_episodes={cfg.eval_episodes}",
           f"--eval_seed={cfg.eval_seed}", "--progress=false", *cfg.magic_args]
    print("$ " + " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True, env=dict(os.environ, HF_HUB_OFFLINE="1"), stdout=subprocess.DEVNULL)
    summary = json.loads((out / "summary.json").read_text())
    return {"num_demos": n, "seed": seed, "steps": summary["steps"], "train_s": summary["train_s"],
            "success_once": summary["success_once"], "success_at_end": summary["success_at_end"], "command": cmd}


def run(cfg: CurveConfig) -> dict:
    cfg.output_root.mkdir(parents=True, exist_ok=True)
    runs = {}
    for n in cfg.num_demos:
        for seed in cfg.seeds:
            path = cfg.output_root / f"{cfg.name}_n{n}_s{seed}.json"
            reused = cfg.reuse / f"magic_s{seed}.json" if cfg.reuse else None
            if path.exists():
                runs[(n, seed)] = json.loads(path.read_text())
                continue
            if reused is not None and reused.exists():
                peer = json.loads(reused.read_text())
                cmd = " ".join(peer["command"])
                # peers.py trains MAGIC for 300 s (about 2900 steps on an idle machine); its steps are recorded
                if f"--num_demos={n} " in cmd + " ":
                    runs[(n, seed)] = {"num_demos": n, "seed": seed, **{k: peer[k] for k in
                                       ("steps", "train_s", "success_once", "success_at_end", "command")},
                                       "from": str(reused)}
                    path.write_text(json.dumps(runs[(n, seed)], indent=2))
                    continue
            result = run_one(cfg, n, seed)
            tmp = path.with_suffix(".tmp")
            tmp.write_text(json.dumps(result, indent=2))
            tmp.replace(path)
            runs[(n, seed)] = result
            print(f"{cfg.name} {n} demos seed {seed}: {result['steps']} steps -> success_once "
                  f"{result['success_once']:.0%}, success_at_end {result['success_at_end']:.0%}", flush=True)
    curve = []
    for n in cfg.num_demos:
        rows = [runs[(n, s)] for s in cfg.seeds]
        curve.append({"num_demos": n, "steps": [r["steps"] for r in rows], "train_s": [r["train_s"] for r in rows],
                      **{m: {"mean": float(np.mean([r[m] for r in rows])), "std": float(np.std([r[m] for r in rows])),
                             "per_seed": [r[m] for r in rows]} for m in ("success_once", "success_at_end")}})
    report = {"task": cfg.task, "dataset_root": str(cfg.dataset_root), "steps": cfg.steps,
              "budget_s": None if cfg.steps else cfg.budget_s, "seeds": cfg.seeds,
              "eval_episodes": cfg.eval_episodes, "eval_seed": cfg.eval_seed, "magic_args": cfg.magic_args,
              "machine": f"{os.cpu_count()} CPU cores, no GPU", "command": runs[(cfg.num_demos[0], cfg.seeds[0])]["command"],
              "curve": curve}
    cfg.results_dir.mkdir(parents=True, exist_ok=True)
    (cfg.results_dir / f"{cfg.name}_demo_curve.json").write_text(json.dumps(report, indent=2))
    if len(cfg.num_demos) > 1:
        plot(report, cfg.results_dir / f"{cfg.name}_demo_curve.png")
    return report


def plot(report: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.5))
    n = [p["num_demos"] for p in report["curve"]]
    for metric in ("success_once", "success_at_end"):
        mean = np.array([p[metric]["mean"] for p in report["curve"]]) * 100
        std = np.array([p[metric]["std"] for p in report["curve"]]) * 100
        ax.errorbar(n, mean, yerr=std, marker="o", capsize=4, label=metric)
    for point in report["curve"]:  # points reused from another run (peers.py) trained for a wall clock
        if report["steps"] and any(st != report["steps"] for st in point["steps"]):
            ax.annotate(f"{min(point['steps'])}-{max(point['steps'])} steps", (point["num_demos"], 3),
                        ha="center", fontsize=7)
    ax.set_xscale("log")
    ax.set_xticks(n, [str(v) for v in n])
    ax.set_ylim(0, 105)
    ax.set_xlabel("demos")
    ax.set_ylabel("success (%)")
    budget = f"{report['steps']} steps" if report["steps"] else f"{report['budget_s']:.0f} s"
    ax.set_title(f"MAGIC offline, {report['task']}, {budget} of training, {len(report['seeds'])} seeds "
                 f"x {report['eval_episodes']} unseen episodes", fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    cfg = parse_config(CurveConfig, "benchmarks/demo_curve.py")
    save_config(cfg, cfg.output_root / f"{cfg.name}_config.json")
    report = run(cfg)
    print(json.dumps([{k: (v["mean"] if isinstance(v, dict) else v) for k, v in p.items()} for p in report["curve"]]))


if __name__ == "__main__":
    main()
