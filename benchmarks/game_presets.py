"""The ablations of Section 3, measured: every preset plays the same game from the same offline checkpoint.

    .venv/bin/python benchmarks/game_presets.py --checkpoint=outputs/demo/train/checkpoints/last/pretrained_model \
        --env_steps=10000 --eval_episodes=20
    # 3 seeds, each from its own offline checkpoint trained on the first 10 demos:
    .venv/bin/python benchmarks/game_presets.py --checkpoint='outputs/fql/offline_n10_s{seed}/checkpoints/last/pretrained_model' \
        --dataset_root=outputs/datasets/pickcube_200 --num_demos=10 --presets='[A0,A1]' --seeds='[0,1,2]' \
        --env_steps=20000 --eval_freq=5000 --eval_episodes=30 --eval_seed=3000000 --results_name=pickcube_n10_game

For each preset (and each `--seeds` seed) `magic-finetune`'s `run_game` starts from `--checkpoint`
(`{seed}` in it is replaced by the seed), plays `--env_steps` env steps (sparse reward; training
episodes from env seed 100 000 + 10 000 * seed), and evaluates before, every `--eval_freq` steps and
after, on the same unseen seeds (`--eval_seed`...) for every preset. Writes per run
`<output_root>/<preset>_s<seed>/` (metrics, curves, summary) and, in `--output_dir`,
`<results_name>.json` and `.png` (success after the game per preset; the evaluation curves, mean and
std over seeds), with H1's two figures when A0 and A1 both ran. A run whose summary exists is reused,
so an interrupted benchmark continues, and presets can run in separate processes (one per core) and
be gathered by a last call with all of them.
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
    checkpoint: str | None = None  # offline pretrained_model folder (e.g. make demo's); `{seed}` is replaced
    presets: list[str] = field(default_factory=lambda: list(PRESETS))
    seeds: list[int] = field(default_factory=lambda: [0])
    task: str = "PickCube-v1"
    dataset_root: Path | None = None  # D_E (default: the game's, the shipped demos)
    num_demos: int | None = None  # D_E = the first N episodes (as the checkpoint was trained)
    env_steps: int = 10_000
    eval_episodes: int = 20
    eval_freq: int = 2500
    eval_seed: int = 1_000_000
    output_root: Path = Path("outputs/bench_game")
    output_dir: Path = REPO_ROOT / "docs" / "results"
    results_name: str = "game_presets"
    successes_join_demos: str = "off"  # the game's own successful episodes join D_E ("frames", "decisions"), every preset
    # the fql actor's pull towards the flow Brain, every preset; None: each preset's own (the direction presets' 10),
    # else the game's default (300 since 2026-12-22; the committed game_presets / pickcube_n10_game figures ran at 10)
    distill_weight: float | None = None
    # Muscle steps the coupling's VJP differentiates, every preset (the game's default, 1, since 2026-12-22; null: the
    # whole unroll, which every committed game_presets / pickcube_n10_game figure ran)
    coupling_flow_steps: int | None = 1


def main() -> None:

    args = parse_config(GamePresetsConfig, "benchmarks/game_presets.py")
    if args.checkpoint is None:
        raise SystemExit("benchmarks/game_presets.py: --checkpoint=<offline pretrained_model folder> is required")
    save_config(args, Path(args.output_root) / f"{args.results_name}_config.json")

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
                data = {} if args.dataset_root is None else {"dataset_root": args.dataset_root,
                                                             "dataset_repo_id": f"local/{args.dataset_root.name}"}
                # A value given here wins over the preset's, as a flag given to magic-finetune does.
                pull = {} if args.distill_weight is None else {"distill_weight": args.distill_weight}
                summary = run_game(GameConfig(
                    policy=PolicySource(path=args.checkpoint.replace("{seed}", str(seed))),
                    env=GameEnvConfig(task=args.task), **data, num_demos=args.num_demos,
                    output_dir=out, resume=resume, preset=preset, seed=seed, env_seed=100_000 + 10_000 * seed,
                    env_steps=args.env_steps, eval_episodes=args.eval_episodes, eval_freq=args.eval_freq,
                    eval_seed=args.eval_seed, save_freq=args.env_steps, log_freq=25, rerun="off", progress=False,
                    successes_join_demos=args.successes_join_demos, coupling_flow_steps=args.coupling_flow_steps,
                    **pull), given_flags=set(pull))
                print(f"{preset} seed {seed}: {summary['success_before']} -> {summary['success_after']} "
                      f"({time.time() - start:.0f} s)", flush=True)
            runs[f"{preset}_s{seed}"] = summary

    table = {preset: runs_row([runs[f"{preset}_s{seed}"] for seed in args.seeds], PRESETS[preset].description)
             for preset in args.presets}
    result = {"task": args.task, "checkpoint": str(args.checkpoint), "env_steps": args.env_steps,
              "num_demos": args.num_demos, "eval_episodes": args.eval_episodes, "eval_seed": args.eval_seed,
              "seeds": args.seeds, "successes_join_demos": args.successes_join_demos, "distill_weight": args.distill_weight,
              "coupling_flow_steps": args.coupling_flow_steps, "machine": "2 CPU cores, no GPU", "presets": table}
    if "A0" in table and "A1" in table:
        result["h1"] = h1(table["A0"]["curve"], table["A1"]["curve"])
    args.output_dir.mkdir(parents=True, exist_ok=True)
    (args.output_dir / f"{args.results_name}.json").write_text(json.dumps(result, indent=2))
    plot(table, args, args.output_dir / f"{args.results_name}.png")
    print(f"{'preset':6} {'once before':>12} {'once after':>11} {'end after':>10} {'beta':>6} {'queries':>8}")
    for preset, row in table.items():
        beta = "-" if row["beta_mean"] is None else f"{row['beta_mean']:.2f}"
        print(f"{preset:6} {row['success_once_before']:12.0%} {row['success_once_after']:11.0%} "
              f"{row['success_at_end_after']:10.0%} {beta:>6} {row['queries_used']:8d}")


def runs_row(per_seed: list[dict], description: str) -> dict:
    """One row of the results table from the runs' summaries (one per seed): before/after, beta, the curve."""
    after = np.array([[r["success_after"]["success_once"], r["success_after"]["success_at_end"]] for r in per_seed])
    betas = [r["beta"]["mean"] for r in per_seed if r["beta"]["mean"] is not None]
    return {
        "description": description,
        "success_once_after": float(after[:, 0].mean()), "success_once_after_std": float(after[:, 0].std()),
        "success_at_end_after": float(after[:, 1].mean()), "success_at_end_after_std": float(after[:, 1].std()),
        "success_once_before": float(np.mean([r["success_before"]["success_once"] for r in per_seed])),
        "success_once_before_std": float(np.std([r["success_before"]["success_once"] for r in per_seed])),
        "success_at_end_before": float(np.mean([r["success_before"]["success_at_end"] for r in per_seed])),
        "beta_mean": float(np.mean(betas)) if betas else None, "queries_used": per_seed[0]["queries"]["used"],
        "curve": curve(per_seed),
        "wall_s": float(np.mean([r["wall_s"] for r in per_seed])),
        "evals": [r["evals"] for r in per_seed],
        # The outcome coupling's A/B per seed ([plain, steered] episodes and successes, its last beta); None otherwise.
        "outcome_trials": [r.get("outcome_trial") for r in per_seed],
    }


def curve(per_seed: list[dict]) -> dict:
    """success_once at each evaluation point: mean and std over seeds (points every seed reached)."""
    steps = sorted(set.intersection(*[{round(e["env_step"], -2) for e in r["evals"]} for r in per_seed]))
    by_seed = [{round(e["env_step"], -2): e["success_once"] for e in r["evals"]} for r in per_seed]
    values = np.array([[seed[s] for s in steps] for seed in by_seed])
    return {"env_step": steps, "success_once_mean": values.mean(0).tolist(), "success_once_std": values.std(0).tolist(),
            "success_once_per_seed": values.tolist()}


def h1(a0: dict, a1: dict) -> dict:
    """H1 at this scale: A0's curve at or above A1's at every point; env steps A0 needs to reach A1's final
    success (mean over seeds), against A1's whole run."""
    points = [s for s in a0["env_step"] if s in a1["env_step"]]
    m0 = dict(zip(a0["env_step"], a0["success_once_mean"]))
    m1 = dict(zip(a1["env_step"], a1["success_once_mean"]))
    final = m1[points[-1]]
    reach = next((s for s in points if m0[s] >= final), None)
    # With no gain for A1 "reaching A1's final success" is trivial: read the gains first.
    return {"a0_gain": m0[points[-1]] - m0[points[0]], "a1_gain": final - m1[points[0]],
            "a0_at_or_above_a1_everywhere": all(m0[s] >= m1[s] for s in points),
            "a1_final_success_once": final, "a0_env_steps_to_reach_it": reach, "a1_env_steps": points[-1],
            "a0_within_half": reach is not None and reach <= points[-1] / 2}


def plot(table: dict, args, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(table)
    long_names = max(len(n) for n in names) > 12  # descriptive labels (gather_games.py) would overlap flat
    fig, (bars, curves) = plt.subplots(1, 2, figsize=(14, 7 if long_names else 5))
    x = np.arange(len(names))
    before = table[names[0]]["success_once_before"]
    bars.bar(x - 0.2, [table[n]["success_once_after"] for n in names], 0.4,
             yerr=[table[n]["success_once_after_std"] for n in names], label="success_once")
    bars.bar(x + 0.2, [table[n]["success_at_end_after"] for n in names], 0.4,
             yerr=[table[n]["success_at_end_after_std"] for n in names], label="success_at_end")
    bars.axhline(before, color="k", ls="--", lw=1, label=f"offline checkpoint (success_once {before:.0%})")
    bars.set_xticks(x, names, rotation=25 if long_names else 0, ha="right" if long_names else "center", fontsize=8)
    bars.set_ylim(0, 1)
    bars.set_title(f"after {args.env_steps} env steps, {args.eval_episodes} unseen seeds, seeds {args.seeds}")
    bars.legend(fontsize=8)
    palette = plt.get_cmap("tab10" if len(names) <= 10 else "tab20")  # past 10 runs tab10 would repeat a colour
    for i, name in enumerate(names):
        c = table[name]["curve"]
        mean, std = np.array(c["success_once_mean"]), np.array(c["success_once_std"])
        curves.plot(c["env_step"], mean, "o-", label=name, color=palette(i % palette.N))
        curves.fill_between(c["env_step"], mean - std, mean + std, alpha=0.2, color=palette(i % palette.N))
    curves.set_xlabel("env step")
    curves.set_ylabel("success_once")
    curves.set_ylim(0, 1)
    curves.set_title(f"evaluation during the game (mean +- std over seeds {args.seeds})")
    if long_names:  # below the axes, where it hides no curve
        curves.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=1)
    else:
        curves.legend(fontsize=8, ncol=2)
    fig.suptitle(f"MAGIC ablations on {args.task} (sparse reward, CPU)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
