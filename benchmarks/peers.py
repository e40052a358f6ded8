"""MAGIC beside LeRobot's own ACT and Diffusion Policy: same demos, same wall-clock budget, same evaluator.

    .venv/bin/python benchmarks/peers.py --dataset_root=outputs/datasets/pickcube_200 --num_demos=100 \
        --budget_s=300 --seeds='[0,1,2]' --eval_episodes=50 --eval_seed=3000000

- MAGIC trains with `magic-train` (in memory) for `budget_s` seconds of training loop.
- ACT and Diffusion train with the real `lerobot-train --policy.type=act|diffusion` on the same
  episodes. lerobot-train has no time limit, so it runs with a large `--steps` and a checkpoint every
  `--peer_save_freq` steps, and is stopped `budget_s` after its first training step (the line
  "Start offline training"); the newest complete checkpoint is evaluated and its step reported.
  Start-up (imports, dataset loading) is not charged to any method.
- All three are evaluated by `lerobot_magic.evaluation.evaluate_policy` (LeRobot's observation
  preprocessing, each policy's own processors, ManiSkill's success_once / success_at_end) on the same
  unseen seeds `eval_seed, eval_seed + 1, ...`.
Per run `<output_root>/<method>_s<seed>/result.json` (a finished run is reused, so an interrupted
benchmark continues); `<results_dir>/peers.json` and `peers.png` (mean +- std over seeds).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lerobot_magic.scripts.cli import parse_config, save_config

REPO_ROOT = Path(__file__).resolve().parents[1]

# Peer settings a LeRobot user would pick for 16-step chunks re-planned every 8 steps (MAGIC's
# horizon and n_action_steps), sized for a CPU. ACT: half LeRobot's default width (the default 40M
# parameters take 2-4 s per step here), LeRobot's default batch 8 (the ACT paper's). Diffusion:
# ManiSkill's state diffusion baseline uses a small U-Net, batch 64 as LeRobot's diffusion example,
# and DDIM with 10 steps keeps evaluation affordable.
PEER_ARGS = {
    "act": ["--policy.chunk_size=16", "--policy.n_action_steps=8", "--policy.dim_model=256",
            "--policy.dim_feedforward=1024", "--batch_size=8"],
    "diffusion": ["--policy.horizon=16", "--policy.n_action_steps=8", "--policy.n_obs_steps=2",
                  "--policy.down_dims=[128,256,512]", "--policy.noise_scheduler_type=DDIM",
                  "--policy.num_inference_steps=10", "--batch_size=64"],
}


@dataclass
class PeersConfig:
    dataset_root: Path = Path("outputs/datasets/pickcube_200")  # a pd_ee_pose state dataset (roll on [0, 2 pi))
    num_demos: int = 100  # the first N episodes
    task: str = "PickCube-v1"
    methods: list[str] = field(default_factory=lambda: ["magic", "act", "diffusion"])
    seeds: list[int] = field(default_factory=lambda: [0, 1, 2])
    budget_s: float = 300.0  # training wall clock per run
    magic_args: list[str] = field(default_factory=list)  # extra magic-train flags
    peer_save_freq: int = 100  # lerobot-train checkpoint interval (steps lost at the stop: < this)
    eval_episodes: int = 50
    eval_seed: int = 3_000_000  # not the tuning seeds (1_000_000...) nor the demo seeds (0...)
    output_root: Path = Path("outputs/peers")
    results_dir: Path = REPO_ROOT / "docs" / "results"
    num_workers: int = 1  # lerobot-train DataLoader workers


def _bin(name: str) -> str:
    local = Path(sys.executable).with_name(name)
    return str(local) if local.exists() else name


def train_magic(cfg: PeersConfig, seed: int, out: Path) -> tuple[Path, dict]:
    cmd = [_bin("magic-train"), f"--dataset_root={cfg.dataset_root}", f"--num_demos={cfg.num_demos}",
           f"--output_dir={out}", "--steps=1000000", f"--time_budget_s={cfg.budget_s}", f"--seed={seed}",
           "--progress=false", *cfg.magic_args]
    print("$ " + " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True, env=dict(os.environ, HF_HUB_OFFLINE="1"), stdout=subprocess.DEVNULL)
    summary = json.loads((out / "summary.json").read_text())
    return Path(summary["checkpoint"]), {"steps": summary["steps"], "train_s": summary["train_s"], "command": cmd}


def _complete(ckpt: Path) -> bool:
    model = ckpt / "pretrained_model"
    return (model / "model.safetensors").exists() and (model / "policy_postprocessor.json").exists()


def train_peer(cfg: PeersConfig, method: str, seed: int, out: Path) -> tuple[Path, dict]:
    episodes = "[" + ",".join(str(i) for i in range(cfg.num_demos)) + "]"
    cmd = [_bin("lerobot-train"), f"--policy.type={method}", f"--dataset.repo_id=local/{cfg.dataset_root.name}",
           f"--dataset.root={cfg.dataset_root}", f"--dataset.episodes={episodes}", f"--output_dir={out}",
           "--steps=10000000", f"--save_freq={cfg.peer_save_freq}", "--log_freq=50", f"--seed={seed}",
           f"--num_workers={cfg.num_workers}", "--policy.push_to_hub=false", "--policy.device=cpu",
           "--wandb.enable=false", *PEER_ARGS[method]]
    print("$ " + " ".join(cmd[:4] + ["--dataset.episodes=[0..N-1]"] + cmd[5:]), flush=True)
    log_path = out.parent / f"{out.name}.log"
    started = threading.Event()
    with open(log_path, "w") as log:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                env=dict(os.environ, HF_HUB_OFFLINE="1"))

        def pump():
            for line in proc.stdout:
                log.write(line)
                if "Start offline training" in line:
                    started.set()

        reader = threading.Thread(target=pump, daemon=True)
        reader.start()
        while not started.wait(1.0):
            if proc.poll() is not None:
                raise RuntimeError(f"lerobot-train {method} exited ({proc.returncode}) before training; see {log_path}")
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < cfg.budget_s and proc.poll() is None:
            time.sleep(0.5)
        train_s = time.perf_counter() - t0
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        reader.join(timeout=5)
    ckpts = sorted((p for p in (out / "checkpoints").iterdir() if p.name.isdigit() and _complete(p)),
                   key=lambda p: int(p.name))
    if not ckpts:
        raise RuntimeError(f"lerobot-train {method} saved no complete checkpoint in {cfg.budget_s} s; lower "
                           f"--peer_save_freq (now {cfg.peer_save_freq}); see {log_path}")
    return ckpts[-1] / "pretrained_model", {"steps": int(ckpts[-1].name), "train_s": round(train_s, 1),
                                            "command": cmd[:4] + [f"--dataset.episodes=[0..{cfg.num_demos - 1}]"] + cmd[5:]}


def evaluate(cfg: PeersConfig, model_dir: Path) -> dict:
    import lerobot_policy_magic  # noqa: F401  (registers magic for the factory)
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    from lerobot_magic.evaluation import evaluate_policy

    config = PreTrainedConfig.from_pretrained(model_dir)
    config.device = "cpu"
    policy = get_policy_class(config.type).from_pretrained(model_dir, config=config)
    pre, post = make_pre_post_processors(config, pretrained_path=str(model_dir))
    result = evaluate_policy(policy, pre, post, task=cfg.task, n_episodes=cfg.eval_episodes, seed=cfg.eval_seed,
                             progress=False)
    return {"success_once": result.success_once, "success_at_end": result.success_at_end,
            "episode_success_once": result.episode_success_once}


def run(cfg: PeersConfig) -> dict:
    cfg.output_root.mkdir(parents=True, exist_ok=True)
    runs = {}
    for seed in cfg.seeds:
        for method in cfg.methods:
            out = cfg.output_root / f"{method}_s{seed}"
            result_path = cfg.output_root / f"{method}_s{seed}.json"
            if result_path.exists():
                runs[(method, seed)] = json.loads(result_path.read_text())
                continue
            shutil.rmtree(out, ignore_errors=True)
            model_dir, train_info = (train_magic(cfg, seed, out) if method == "magic"
                                     else train_peer(cfg, method, seed, out))
            result = {"method": method, "seed": seed, **train_info, **evaluate(cfg, model_dir)}
            tmp = result_path.with_suffix(".tmp")
            tmp.write_text(json.dumps(result, indent=2))
            tmp.replace(result_path)
            runs[(method, seed)] = result
            print(f"{method} seed {seed}: {result['steps']} steps in {result['train_s']} s -> success_once "
                  f"{result['success_once']:.0%}, success_at_end {result['success_at_end']:.0%}", flush=True)
    table = {}
    for method in cfg.methods:
        rows = [runs[(method, s)] for s in cfg.seeds]
        table[method] = {
            metric: {"mean": float(np.mean([r[metric] for r in rows])), "std": float(np.std([r[metric] for r in rows])),
                     "per_seed": [r[metric] for r in rows]}
            for metric in ("success_once", "success_at_end")
        }
        table[method]["steps"] = [r["steps"] for r in rows]
        table[method]["train_s"] = [r["train_s"] for r in rows]
        table[method]["command"] = rows[0]["command"]
    report = {"task": cfg.task, "dataset_root": str(cfg.dataset_root), "num_demos": cfg.num_demos,
              "budget_s": cfg.budget_s, "seeds": cfg.seeds, "eval_episodes": cfg.eval_episodes,
              "eval_seed": cfg.eval_seed, "machine": f"{os.cpu_count()} CPU cores, no GPU", "methods": table}
    cfg.results_dir.mkdir(parents=True, exist_ok=True)
    (cfg.results_dir / "peers.json").write_text(json.dumps(report, indent=2))
    plot(report, cfg.results_dir / "peers.png")
    return report


def plot(report: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = list(report["methods"])
    fig, ax = plt.subplots(figsize=(6, 3.5))
    x = np.arange(len(methods))
    for k, metric in enumerate(("success_once", "success_at_end")):
        means = [report["methods"][m][metric]["mean"] * 100 for m in methods]
        stds = [report["methods"][m][metric]["std"] * 100 for m in methods]
        ax.bar(x + (k - 0.5) * 0.38, means, 0.38, yerr=stds, capsize=4, label=metric)
    ax.set_xticks(x, [f"{m}\n{min(report['methods'][m]['steps'])}-{max(report['methods'][m]['steps'])} steps"
                      for m in methods])
    ax.set_ylim(0, 105)
    ax.set_ylabel("success (%)")
    ax.set_title(f"{report['task']}, {report['num_demos']} demos, {report['budget_s']:.0f} s training, "
                 f"{len(report['seeds'])} seeds x {report['eval_episodes']} unseen episodes", fontsize=8)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    cfg = parse_config(PeersConfig, "benchmarks/peers.py")
    save_config(cfg, cfg.output_root / "peers_config.json")
    report = run(cfg)
    print(json.dumps({m: {k: v["mean"] for k, v in r.items() if isinstance(v, dict)} for m, r in report["methods"].items()}))


if __name__ == "__main__":
    main()
